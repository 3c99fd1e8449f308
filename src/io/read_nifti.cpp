// NIfTI-1 reader (.nii, .nii.gz, .hdr + .img). The 348-byte header is decoded field
// by field at its fixed offsets (nifti1.h), in the byte order given by sizeof_hdr.
// NIfTI world coordinates are RAS; they are mapped to LPS by negating x and y.

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

#include "core/errors.h"
#include "core/memory.h"
#include "io/io_detail.h"

namespace ctmesh::io::detail {

namespace fs = std::filesystem;

namespace {

struct Bytes {
  const std::uint8_t* p;
  std::size_t n;
  bool swap;
  template <typename T>
  T get(std::size_t off) const {
    std::uint8_t b[sizeof(T)];
    std::memcpy(b, p + off, sizeof(T));
    if (swap) std::reverse(b, b + sizeof(T));
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
  }
};

bool is_gzip(const std::vector<std::uint8_t>& b) { return b.size() >= 2 && b[0] == 0x1f && b[1] == 0x8b; }

}  // namespace

Partial read_nifti(const fs::path& file) {
  std::vector<std::uint8_t> raw = read_file(file);
  if (is_gzip(raw)) raw = inflate_all(raw.data(), raw.size(), memory_budget_bytes(), file);
  if (raw.size() < 348) fail(file, "NIfTI header is truncated (" + std::to_string(raw.size()) + " of 348 bytes)");
  std::int32_t sizeof_hdr;
  std::memcpy(&sizeof_hdr, raw.data(), 4);
  bool swap = false;
  if (sizeof_hdr != 348) {
    std::uint8_t b[4];
    std::memcpy(b, raw.data(), 4);
    std::reverse(b, b + 4);
    std::memcpy(&sizeof_hdr, b, 4);
    if (sizeof_hdr != 348) fail(file, "not a NIfTI-1 file (sizeof_hdr is not 348)");
    swap = true;
  }
  const Bytes h{raw.data(), raw.size(), swap};
  const std::string magic(reinterpret_cast<const char*>(raw.data()) + 344, 3);
  const bool single = magic == "n+1";
  if (!single && magic != "ni1") {
    if (std::memcmp(raw.data() + 344, "n+2", 3) == 0) fail(file, "NIfTI-2 is not supported");
    fail(file, "NIfTI magic is neither 'n+1' nor 'ni1' (ANALYZE 7.5 is not supported)");
  }
  Partial r;
  r.report.format = "nifti";
  r.report.declared_space = "RAS (NIfTI)";
  const int ndim = h.get<std::int16_t>(40);
  if (ndim < 1 || ndim > 7) fail(file, "invalid dim[0] = " + std::to_string(ndim));
  std::array<long long, 3> dims{1, 1, 1};
  for (int a = 0; a < std::min(ndim, 3); ++a) dims[static_cast<std::size_t>(a)] = h.get<std::int16_t>(42 + 2 * a);
  for (int a = 3; a < ndim; ++a)
    if (h.get<std::int16_t>(42 + 2 * a) > 1)
      fail(file, "NIfTI with " + std::to_string(ndim) + " dimensions (dim[" + std::to_string(a + 1) + "] = " +
                     std::to_string(h.get<std::int16_t>(42 + 2 * a)) + ") is not a single 3-D volume");
  const int datatype = h.get<std::int16_t>(70);
  Scalar type;
  switch (datatype) {
    case 2: type = Scalar::uint8; break;
    case 4: type = Scalar::int16; break;
    case 8: type = Scalar::int32; break;
    case 16: type = Scalar::float32; break;
    case 64: type = Scalar::float64; break;
    case 256: type = Scalar::int8; break;
    case 512: type = Scalar::uint16; break;
    case 768: type = Scalar::uint32; break;
    case 1024: type = Scalar::int64; break;
    case 1280: type = Scalar::uint64; break;
    default: fail(file, "unsupported NIfTI datatype " + std::to_string(datatype) + " (complex, RGB or unknown)");
  }
  r.report.stored_type = scalar_name(type);
  float pixdim[8];
  for (int a = 0; a < 8; ++a) pixdim[a] = h.get<float>(76 + 4 * a);
  const float vox_offset = h.get<float>(108);
  const float scl_slope = h.get<float>(112);
  const float scl_inter = h.get<float>(116);
  const int xyzt = static_cast<std::uint8_t>(raw[123]);
  const int qform_code = h.get<std::int16_t>(252);
  const int sform_code = h.get<std::int16_t>(254);
  double to_mm = 1.0;
  switch (xyzt & 7) {
    case 1: to_mm = 1000.0; break;  // metre
    case 3: to_mm = 1e-3; break;    // micron
    default: break;                 // 2 = mm; 0 = unknown, mm assumed
  }
  if ((xyzt & 7) == 0) r.report.warnings.push_back("NIfTI spatial unit unknown: mm assumed");

  Eigen::Matrix3d d;
  Eigen::Vector3d o;
  if (sform_code > 0) {
    for (int row = 0; row < 3; ++row) {
      for (int c = 0; c < 3; ++c) d(row, c) = h.get<float>(280 + 16 * row + 4 * c);
      o[row] = h.get<float>(280 + 16 * row + 12);
    }
    r.report.declared_space += ", sform";
  } else if (qform_code > 0) {
    const double b = h.get<float>(256), c = h.get<float>(260), dd = h.get<float>(264);
    const double a = std::sqrt(std::max(0.0, 1.0 - (b * b + c * c + dd * dd)));
    Eigen::Matrix3d R;
    R << a * a + b * b - c * c - dd * dd, 2 * (b * c - a * dd), 2 * (b * dd + a * c),
        2 * (b * c + a * dd), a * a + c * c - b * b - dd * dd, 2 * (c * dd - a * b),
        2 * (b * dd - a * c), 2 * (c * dd + a * b), a * a + dd * dd - c * c - b * b;
    const double qfac = pixdim[0] < 0 ? -1.0 : 1.0;
    d.col(0) = R.col(0) * pixdim[1];
    d.col(1) = R.col(1) * pixdim[2];
    d.col(2) = R.col(2) * pixdim[3] * qfac;
    o = Eigen::Vector3d(h.get<float>(268), h.get<float>(272), h.get<float>(276));
    r.report.declared_space += ", qform";
  } else {
    d = Eigen::Vector3d(pixdim[1], pixdim[2], pixdim[3]).asDiagonal();
    o.setZero();
    r.report.warnings.push_back("NIfTI without sform or qform: orientation unknown, pixdim spacing and RAS axes assumed");
  }
  for (int a = ndim; a < 3; ++a)
    if (d.col(a).norm() == 0) d(a, a) = 1.0;
  const Eigen::Matrix3d ras_to_lps = Eigen::Vector3d(-1, -1, 1).asDiagonal();
  d = ras_to_lps * d * to_mm;
  o = ras_to_lps * o * to_mm;

  Grid& g = r.volume.grid;
  g.nx = static_cast<int>(dims[0]);
  g.ny = static_cast<int>(dims[1]);
  g.nz = static_cast<int>(dims[2]);
  const std::size_t count = checked_voxel_count(dims, 0, file);
  set_geometry(g, d, o, file);
  const std::size_t bytes = count * scalar_size(type);

  std::vector<std::uint8_t> img_data;
  const std::uint8_t* data = nullptr;
  std::size_t avail = 0;
  fs::path data_path = file;
  if (!std::isfinite(vox_offset) || vox_offset < 0) fail(file, "invalid vox_offset");
  // Beyond any file this reader holds in memory (and a float above 2^64 does not convert).
  if (vox_offset > static_cast<float>(std::numeric_limits<std::uint32_t>::max()))
    fail(file, "vox_offset " + num(vox_offset) + " is beyond the end of the file (truncated)");
  const auto off = static_cast<std::size_t>(vox_offset);
  if (single) {
    if (off < 348) fail(file, "vox_offset " + std::to_string(off) + " points into the header");
    if (off > raw.size()) fail(file, "vox_offset is beyond the end of the file (truncated)");
    data = raw.data() + off;
    avail = raw.size() - off;
    r.report.files_read = 1;
  } else {
    data_path = file;
    std::string name = file.filename().string();
    const std::string lname = lower(name);
    if (lname.size() > 7 && lname.compare(lname.size() - 7, 7, ".hdr.gz") == 0)
      data_path.replace_filename(name.substr(0, name.size() - 7) + ".img.gz");
    else
      data_path.replace_extension(".img");
    std::error_code ec;
    if (!fs::exists(data_path, ec)) fail(file, "NIfTI image file " + data_path.string() + " not found");
    img_data = read_file(data_path);
    if (is_gzip(img_data)) img_data = inflate_all(img_data.data(), img_data.size(), memory_budget_bytes(), data_path);
    if (off > img_data.size()) fail(data_path, "vox_offset is beyond the end of the file (truncated)");
    data = img_data.data() + off;
    avail = img_data.size() - off;
    r.report.files_read = 2;
  }
  r.report.encoding = lower(file.string()).size() > 3 && lower(file.extension().string()) == ".gz" ? "gzip" : "raw";
  if (avail < bytes)
    fail(data_path, "holds " + std::to_string(avail) + " data bytes, fewer than the " + std::to_string(bytes) +
                        " the header announces (truncated)");
  if (avail > bytes)
    fail(data_path, "holds " + std::to_string(avail) + " data bytes, more than the " + std::to_string(bytes) +
                        " the header announces (over-long data)");
  r.volume.values.resize(count);
  decode_samples(data, count, type, swap ? true : false, r.volume.values.data(), data_path);
  // decode_samples takes the file's byte order; on this little-endian host swap == big endian.
  if (std::isfinite(scl_slope) && scl_slope != 0.0f && std::isfinite(scl_inter) &&
      !(scl_slope == 1.0f && scl_inter == 0.0f)) {
    for (std::size_t n = 0; n < r.volume.values.size(); ++n) {
      const double v = static_cast<double>(r.volume.values[n]) * scl_slope + scl_inter;
      if (!fits_float(v))
        fail(file, "sample " + std::to_string(n) + " times scl_slope " + num(scl_slope) + " plus scl_inter " +
                       num(scl_inter) + " is outside the float range");
      r.volume.values[n] = static_cast<float>(v);
    }
    r.report.rescale_slope = scl_slope;
    r.report.rescale_intercept = scl_inter;
  }
  return r;
}

}  // namespace ctmesh::io::detail
