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

/// Reads the image size from the PNG IHDR or the first TIFF IFD and refuses, before OpenCV
/// decodes anything, an image whose decoded pixels exceed the memory budget or (PNG) could
/// not come from a deflate stream of this file's size. Unknown layouts are left to OpenCV.
void check_image_header(const fs::path& f) {
  const std::uintmax_t file_size = file_size_checked(f);
  std::ifstream in(f, std::ios::binary);
  std::string b(std::size_t{1} << 16, '\0');
  in.read(&b[0], static_cast<std::streamsize>(b.size()));
  b.resize(static_cast<std::size_t>(std::max<std::streamsize>(0, in.gcount())));
  std::uint64_t w = 0, h = 0, channels = 1, bytes_per_sample = 1;
  bool png = false;
  if (b.size() >= 26 && b.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0 && b.compare(12, 4, "IHDR") == 0) {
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
  } else if (b.size() >= 8 && (b.compare(0, 4, "II*\0", 4) == 0 || b.compare(0, 4, std::string("MM\0*", 4)) == 0)) {
    const bool big = b[0] == 'M';
    const std::uint32_t ifd = get_u32(b, 4, big);
    if (ifd > b.size() - 2) return;  // IFD beyond the first 64 KiB: OpenCV checks it
    const std::uint32_t entries = get_u16(b, ifd, big);
    for (std::uint32_t e = 0; e < entries; ++e) {
      const std::size_t o = ifd + 2 + 12 * static_cast<std::size_t>(e);
      if (o + 12 > b.size()) break;
      const std::uint32_t tag = get_u16(b, o, big), type = get_u16(b, o + 2, big);
      const std::uint32_t value = type == 3 ? get_u16(b, o + 8, big) : get_u32(b, o + 8, big);  // SHORT or LONG
      if (tag == 256) w = value;
      else if (tag == 257) h = value;
      else if (tag == 277) channels = std::max<std::uint64_t>(1, value);
      else if (tag == 258 && type == 3 && get_u32(b, o + 4, big) == 1) bytes_per_sample = std::max<std::uint64_t>(1, value / 8);
    }
    // OpenCV may decode to 4 channels and 16-bit samples whatever the file stores.
    channels = std::max<std::uint64_t>(channels, 4);
    bytes_per_sample = std::max<std::uint64_t>(bytes_per_sample, 2);
  } else {
    return;
  }
  if (w == 0 || h == 0) return;  // OpenCV refuses these
  const std::size_t pixels = saturating_mul(static_cast<std::size_t>(w), static_cast<std::size_t>(h));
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
