// Image-stack reader: one 8/16-bit greyscale PNG or TIFF per slice (OpenCV
// imgcodecs), files in natural name order (slice_2 before slice_10). The images
// carry no geometry: spacing comes from ReadVolumeParams, origin 0, axes LPS identity.

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>

#include "core/errors.h"
#include "io/io_detail.h"

namespace ctmesh::io::detail {

namespace fs = std::filesystem;

namespace {

cv::Mat load(const fs::path& f) {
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
  r.report.encoding = lower(files.front().extension().string()).substr(1);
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
