// NRRD writer. The header is plain text with %.17g numbers so that geometry
// round-trips exactly through read_volume().

#include "io/write_nrrd.h"

#include <zlib.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <sstream>

#include "core/atomic_file.h"
#include "core/errors.h"

namespace ctmesh::io {

namespace fs = std::filesystem;

void WriteNrrdParams::validate() const {
  if (gzip_level < 1 || gzip_level > 9)
    throw InvalidParameter("WriteNrrdParams.gzip_level = " + std::to_string(gzip_level) + " must be in 1..9");
}

namespace {

std::string num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  // Shortest representation that round-trips (most spacings are short decimals).
  for (int prec = 6; prec < 17; ++prec) {
    char shorter[40];
    std::snprintf(shorter, sizeof shorter, "%.*g", prec, v);
    if (std::strtod(shorter, nullptr) == v) return shorter;
  }
  return buf;
}

std::string vec(const Eigen::Vector3d& v) { return "(" + num(v.x()) + "," + num(v.y()) + "," + num(v.z()) + ")"; }

/// True when slice_z_mm[k] == k * step exactly enough that the uniform header reproduces it.
bool slices_uniform(const Grid& g, double step) {
  for (int k = 0; k < g.nz; ++k) {
    const double z = g.slice_z_mm[static_cast<std::size_t>(k)];
    if (std::abs(z - k * step) > 1e-9 * std::max(1.0, std::abs(z))) return false;
  }
  return true;
}

std::string header(const Grid& g, const char* type, const char* unit, bool gzip) {
  const double step = g.nz > 1 ? g.mean_slice_step_mm() : 1.0;
  std::ostringstream h;
  h << "NRRD0004\n# Written by ctmesh (src/io/write_nrrd.cpp)\n";
  h << "type: " << type << "\ndimension: 3\nspace: left-posterior-superior\n";
  h << "sizes: " << g.nx << " " << g.ny << " " << g.nz << "\n";
  h << "space directions: " << vec(g.axes.col(0) * g.spacing_x_mm) << " " << vec(g.axes.col(1) * g.spacing_y_mm)
    << " " << vec(g.axes.col(2) * step) << "\n";
  h << "kinds: domain domain domain\nendian: little\nencoding: " << (gzip ? "gzip" : "raw") << "\n";
  h << "space origin: " << vec(g.origin_lps_mm) << "\n";
  h << "ctmesh_unit:=" << unit << "\n";
  if (!slices_uniform(g, step)) {
    h << "ctmesh_slice_z_mm:=";
    for (int k = 0; k < g.nz; ++k) h << (k ? " " : "") << num(g.slice_z_mm[static_cast<std::size_t>(k)]);
    h << "\n";
  }
  h << "\n";
  return h.str();
}

struct FileCloser {
  void operator()(std::FILE* f) const { if (f) std::fclose(f); }
};

void write_bytes(const fs::path& target, const std::string& head, const void* data, std::size_t bytes,
                 const WriteNrrdParams& params) {
  write_file_atomically(target, [&](const fs::path& tmp) {
    std::unique_ptr<std::FILE, FileCloser> f(std::fopen(tmp.c_str(), "wb"));
    if (!f) throw IoError(target.string() + ": cannot create the file (" + std::strerror(errno) + ")");
    auto put = [&](const void* p, std::size_t n) {
      if (n && std::fwrite(p, 1, n, f.get()) != n)
        throw IoError(target.string() + ": write failed (" + std::strerror(errno) + ")");
    };
    put(head.data(), head.size());
    if (!params.gzip) {
      put(data, bytes);
    } else {
      z_stream zs{};
      if (deflateInit2(&zs, params.gzip_level, Z_DEFLATED, 16 + MAX_WBITS, 8, Z_DEFAULT_STRATEGY) != Z_OK)
        throw IoError(target.string() + ": zlib initialisation failed");
      std::vector<std::uint8_t> out(1 << 20);
      const auto* in = static_cast<const std::uint8_t*>(data);
      std::size_t pos = 0;
      int rc = Z_OK;
      try {
        do {
          const std::size_t n = std::min<std::size_t>(std::size_t{1} << 30, bytes - pos);
          zs.next_in = const_cast<Bytef*>(in + pos);
          zs.avail_in = static_cast<uInt>(n);
          pos += n;
          const int flush = pos >= bytes ? Z_FINISH : Z_NO_FLUSH;
          do {
            zs.next_out = out.data();
            zs.avail_out = static_cast<uInt>(out.size());
            rc = deflate(&zs, flush);
            if (rc == Z_STREAM_ERROR) throw IoError(target.string() + ": zlib compression failed");
            put(out.data(), out.size() - zs.avail_out);
          } while (zs.avail_out == 0);
        } while (pos < bytes);
      } catch (...) {
        deflateEnd(&zs);
        throw;
      }
      deflateEnd(&zs);
      if (rc != Z_STREAM_END) throw IoError(target.string() + ": zlib compression did not finish");
    }
    if (std::fflush(f.get()) != 0) throw IoError(target.string() + ": write failed (" + std::strerror(errno) + ")");
    if (std::fclose(f.release()) != 0) throw IoError(target.string() + ": close failed (" + std::strerror(errno) + ")");
  });
}

template <typename T>
std::vector<T> convert(const std::vector<float>& values) {
  std::vector<T> out(values.size());
  for (std::size_t n = 0; n < values.size(); ++n) out[n] = static_cast<T>(values[n]);
  return out;
}

template <typename T>
void write_as(const Volume& v, const fs::path& path, const char* type, const char* unit, const WriteNrrdParams& p) {
  const auto data = convert<T>(v.values);
  write_bytes(path, header(v.grid, type, unit, p.gzip), data.data(), data.size() * sizeof(T), p);
}

}  // namespace

void write_nrrd(const Volume& volume, const fs::path& path, const WriteNrrdParams& params) {
  params.validate();
  volume.validate();
  // Smallest type that stores every sample exactly (the data is little endian on
  // every platform we build for; the header says so).
  bool integral = true;
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (float v : volume.values) {
    lo = std::min(lo, v);
    hi = std::max(hi, v);
    if (integral && v != std::nearbyint(v)) integral = false;
  }
  const char* unit = volume.unit == ValueUnit::hounsfield ? "hounsfield" : "raw";
  // float holds integers exactly up to 2^24, so int32 never loses anything above that either.
  if (integral && lo >= 0 && hi <= 255) return write_as<std::uint8_t>(volume, path, "uint8", unit, params);
  if (integral && lo >= -128 && hi <= 127) return write_as<std::int8_t>(volume, path, "int8", unit, params);
  if (integral && lo >= 0 && hi <= 65535) return write_as<std::uint16_t>(volume, path, "uint16", unit, params);
  if (integral && lo >= -32768 && hi <= 32767) return write_as<std::int16_t>(volume, path, "int16", unit, params);
  if (integral && lo >= -2147483648.0f && hi < 2147483648.0f)
    return write_as<std::int32_t>(volume, path, "int32", unit, params);
  write_bytes(path, header(volume.grid, "float", unit, params.gzip), volume.values.data(),
              volume.values.size() * sizeof(float), params);
}

void write_nrrd(const Mask& mask, const fs::path& path, const WriteNrrdParams& params) {
  params.validate();
  mask.grid.validate("mask for " + path.string());
  if (mask.labels.size() != mask.grid.voxel_count())
    throw InvalidInput("mask for " + path.string() + ": " + std::to_string(mask.labels.size()) + " labels for " +
                       std::to_string(mask.grid.voxel_count()) + " voxels");
  write_bytes(path, header(mask.grid, "uint8", "label", params.gzip), mask.labels.data(), mask.labels.size(), params);
}

}  // namespace ctmesh::io
