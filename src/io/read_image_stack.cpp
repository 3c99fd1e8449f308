// Image-stack reader: one 8/16-bit greyscale PNG or TIFF per slice (OpenCV
// imgcodecs), files in natural name order (slice_2 before slice_10). The images
// carry no geometry: spacing comes from ReadVolumeParams, origin 0, axes LPS identity.

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <string>

#include "core/errors.h"
#include "core/memory.h"
#include "io/io_detail.h"

namespace ctmesh::io::detail {

namespace fs = std::filesystem;

namespace {

std::uint32_t get_u32(const std::string& b, std::size_t o, bool big) {
  std::uint32_t v = 0;
  for (int k = 0; k < 4; ++k) {
    const auto byte = static_cast<std::uint32_t>(static_cast<unsigned char>(b[o + static_cast<std::size_t>(big ? k : 3 - k)]));
    v = (v << 8) | byte;
  }
  return v;
}

std::uint32_t get_u16(const std::string& b, std::size_t o, bool big) {
  const auto b0 = static_cast<unsigned char>(b[o]), b1 = static_cast<unsigned char>(b[o + 1]);
  return big ? (b0 << 8u) | b1 : (b1 << 8u) | b0;
}

std::uint64_t get_u64(const std::string& b, std::size_t o, bool big) {
  const std::uint64_t hi = get_u32(b, o + (big ? 0 : 4), big), lo = get_u32(b, o + (big ? 4 : 0), big);
  return (hi << 32) | lo;
}

/// `bytes` bytes of `f` from `offset` (fewer at the end of the file).
std::string read_at(const fs::path& f, std::uint64_t offset, std::size_t bytes) {
  std::ifstream in(f, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(offset));
  std::string b(bytes, '\0');
  if (!in) return {};
  in.read(&b[0], static_cast<std::streamsize>(bytes));
  b.resize(static_cast<std::size_t>(std::max<std::streamsize>(0, in.gcount())));
  return b;
}

/// Sizes a TIFF's first IFD announces (classic TIFF and BigTIFF).
struct TiffSizes {
  std::uint64_t width = 0, height = 0, tile_width = 0, tile_height = 0, channels = 1, bytes_per_sample = 1;
};

TiffSizes tiff_sizes(const fs::path& f, const std::string& head, std::uintmax_t file_size) {
  const bool big = head[0] == 'M';
  const bool bigtiff = get_u16(head, 2, big) == 43;
  if (bigtiff && head.size() < 16) fail(f, "truncated BigTIFF header");
  const std::uint64_t ifd = bigtiff ? get_u64(head, 8, big) : get_u32(head, 4, big);
  const std::size_t count_bytes = bigtiff ? 8 : 2, entry_bytes = bigtiff ? 20 : 12;
  if (ifd < 8 || ifd + count_bytes > file_size) fail(f, "TIFF directory offset " + std::to_string(ifd) + " lies outside the file");
  const std::string n = read_at(f, ifd, count_bytes);
  if (n.size() != count_bytes) fail(f, "truncated TIFF directory");
  const std::uint64_t entries = bigtiff ? get_u64(n, 0, big) : get_u16(n, 0, big);
  if (entries == 0 || entries > 4096 || ifd + count_bytes + entries * entry_bytes > file_size)
    fail(f, "TIFF directory of " + std::to_string(entries) + " entries does not fit in the file");
  const std::string d = read_at(f, ifd + count_bytes, static_cast<std::size_t>(entries * entry_bytes));
  TiffSizes t;
  for (std::size_t o = 0; o + entry_bytes <= d.size(); o += entry_bytes) {
    const std::uint32_t tag = get_u16(d, o, big), type = get_u16(d, o + 2, big);
    const std::size_t at = o + (bigtiff ? 12 : 8);
    // SHORT, LONG or (BigTIFF) LONG8, stored in the entry itself when single-valued
    const std::uint64_t value = type == 3 ? get_u16(d, at, big) : type == 16 && bigtiff ? get_u64(d, at, big) : get_u32(d, at, big);
    if (tag == 256) t.width = value;
    else if (tag == 257) t.height = value;
    else if (tag == 322) t.tile_width = value;
    else if (tag == 323) t.tile_height = value;
    else if (tag == 277) t.channels = std::max<std::uint64_t>(1, value);
    else if (tag == 258 && type == 3) t.bytes_per_sample = std::max<std::uint64_t>(1, (value + 7) / 8);
  }
  if (t.width == 0 || t.height == 0) fail(f, "TIFF without an image width and height");
  return t;
}

/// Reads the image size from the PNG IHDR or the first TIFF IFD and refuses, before OpenCV
/// decodes anything, an image whose decoded pixels (or TIFF tile buffer) exceed the memory budget
/// or (PNG) could not come from a deflate stream of this file's size. Anything that is neither
/// PNG nor TIFF is refused too: OpenCV would also decode PGM, BMP, JPEG, HDR, ... headers, which
/// can announce gigabytes (found by fuzz_image_stack: a 3.7 GB allocation).
void check_image_header(const fs::path& f) {
  const std::uintmax_t file_size = file_size_checked(f);
  const std::string b = read_at(f, 0, 64);
  std::uint64_t w = 0, h = 0, buffer_pixels = 0, channels = 1, bytes_per_sample = 1;
  bool png = false;
  if (b.size() >= 8 && b.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0) {
    if (b.size() < 26 || b.compare(12, 4, "IHDR") != 0) fail(f, "PNG without an IHDR chunk first (truncated or corrupt)");
    png = true;
    w = get_u32(b, 16, true);
    h = get_u32(b, 20, true);
    bytes_per_sample = static_cast<unsigned char>(b[24]) == 16 ? 2 : 1;
    switch (static_cast<unsigned char>(b[25])) {
      case 2: case 3: channels = 3; break;  // RGB; palette (expanded to BGR by OpenCV)
      case 4: channels = 2; break;
      case 6: channels = 4; break;
      default: channels = 1; break;
    }
    if (w == 0 || h == 0) fail(f, "PNG of " + std::to_string(w) + "x" + std::to_string(h) + " pixels");
  } else if (b.size() >= 8 && (b.compare(0, 2, "II") == 0 || b.compare(0, 2, "MM") == 0) &&
             (get_u16(b, 2, b[0] == 'M') == 42 || get_u16(b, 2, b[0] == 'M') == 43)) {
    const TiffSizes t = tiff_sizes(f, b, file_size);
    w = t.width;
    h = t.height;
    buffer_pixels = saturating_mul(static_cast<std::size_t>(t.tile_width), static_cast<std::size_t>(t.tile_height));
    // OpenCV may decode to 4 channels and 16-bit samples whatever the file stores.
    channels = std::max<std::uint64_t>(t.channels, 4);
    bytes_per_sample = std::max<std::uint64_t>(t.bytes_per_sample, 2);
  } else {
    fail(f, "not a PNG or TIFF image");
  }
  const std::size_t pixels =
      std::max<std::size_t>(saturating_mul(static_cast<std::size_t>(w), static_cast<std::size_t>(h)), buffer_pixels);
  const std::size_t decoded = saturating_mul(pixels, static_cast<std::size_t>(channels * bytes_per_sample));
  check_allocation(decoded, where(f) + std::to_string(w) + "x" + std::to_string(h) + " image");
  if (png && decoded / kMaxDeflateRatio > file_size + kDeflateSlack)
    fail(f, "PNG of " + std::to_string(w) + "x" + std::to_string(h) + " pixels cannot fit in " +
                std::to_string(file_size) + " bytes (truncated or corrupt header)");
}

cv::Mat load(const fs::path& f) {
  check_image_header(f);
  cv::Mat m;
  try {
    m = cv::imread(f.string(), cv::IMREAD_UNCHANGED | cv::IMREAD_ANYDEPTH);
  } catch (const cv::Exception& e) {
    fail(f, std::string("cannot decode the image (") + e.what() + ")");
  }
  if (m.empty()) fail(f, "not a readable PNG/TIFF image");
  if (m.dims != 2) fail(f, "image is not 2-D");
  const int depth = m.depth();
  if (depth != CV_8U && depth != CV_8S && depth != CV_16U && depth != CV_16S && depth != CV_32F)
    fail(f, "unsupported image sample type (expected 8/16-bit integer or 32-bit float)");
  if (m.channels() == 1) return m;
  if (m.channels() == 3 || m.channels() == 4) {
    std::vector<cv::Mat> ch;
    cv::split(m, ch);
    if (cv::countNonZero(ch[0] != ch[1]) == 0 && cv::countNonZero(ch[0] != ch[2]) == 0) return ch[0];
    fail(f, "colour image (channels differ): a CT slice must be greyscale");
  }
  fail(f, "image with " + std::to_string(m.channels()) + " channels is not greyscale");
}

const char* depth_name(int depth) {
  switch (depth) {
    case CV_8U: return "uint8";
    case CV_8S: return "int8";
    case CV_16U: return "uint16";
    case CV_16S: return "int16";
    default: return "float32";
  }
}

}  // namespace

Partial read_image_stack(const fs::path& input, const std::vector<fs::path>& files, const ReadVolumeParams& params) {
  if (files.empty()) fail(input, "no PNG/TIFF images");
  Partial r;
  r.report.format = "image-stack";
  r.report.declared_space = "none (image stack)";
  // A single image is recognised by its magic bytes, so it may have no extension.
  const std::string ext = lower(files.front().extension().string());
  r.report.encoding = ext.size() > 1 ? ext.substr(1) : "png/tiff";
  const cv::Mat first = load(files.front());
  const int nx = first.cols, ny = first.rows, nz = static_cast<int>(files.size());
  const std::size_t count = checked_voxel_count({nx, ny, nz}, 0, input);
  r.report.stored_type = depth_name(first.depth());
  Grid& g = r.volume.grid;
  g.nx = nx;
  g.ny = ny;
  g.nz = nz;
  Eigen::Matrix3d d = Eigen::Vector3d(params.stack_spacing_mm[0], params.stack_spacing_mm[1], params.stack_spacing_mm[2]).asDiagonal();
  set_geometry(g, d, Eigen::Vector3d::Zero(), input);
  if (!params.stack_spacing_given)
    r.report.warnings.push_back("image stack without --spacing: 1 x 1 x 1 mm voxels assumed");
  r.report.warnings.push_back("image stack: no patient orientation, axes taken as LPS with origin 0");
  r.volume.values.resize(count);
  const std::size_t plane = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  for (int k = 0; k < nz; ++k) {
    const fs::path& f = files[static_cast<std::size_t>(k)];
    cv::Mat m = k == 0 ? first : load(f);
    if (m.cols != nx || m.rows != ny)
      fail(input, "images of mixed sizes: " + files.front().filename().string() + " is " + std::to_string(nx) + "x" +
                      std::to_string(ny) + ", " + f.filename().string() + " is " + std::to_string(m.cols) + "x" +
                      std::to_string(m.rows));
    if (m.depth() != first.depth())
      fail(input, "images of mixed sample types: " + f.filename().string() + " is " + depth_name(m.depth()) +
                      ", the first is " + depth_name(first.depth()));
    cv::Mat f32;
    m.convertTo(f32, CV_32F, params.stack_rescale_slope, params.stack_rescale_intercept);
    float* out = r.volume.values.data() + plane * static_cast<std::size_t>(k);
    for (int j = 0; j < ny; ++j) {
      const float* row = f32.ptr<float>(j);
      std::copy(row, row + nx, out + static_cast<std::size_t>(j) * static_cast<std::size_t>(nx));
    }
    if (first.depth() == CV_32F)
      for (std::size_t p = 0; p < plane; ++p)
        if (!std::isfinite(out[p])) fail(f, "pixel " + std::to_string(p) + " is NaN or infinite");
  }
  r.report.files_read = files.size();
  r.report.rescale_slope = params.stack_rescale_slope;
  r.report.rescale_intercept = params.stack_rescale_intercept;
  if (params.stack_rescale_to_hu) {
    r.unit_hint = UnitHint::hounsfield;
    r.unit_reason = "image-stack rescale to HU";
  } else {
    r.unit_hint = UnitHint::raw;
    r.unit_reason = "image stack without rescale to HU";
  }
  return r;
}

}  // namespace ctmesh::io::detail
