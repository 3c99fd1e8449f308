#include "io/io_detail.h"

#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "core/errors.h"
#include "core/memory.h"

namespace ctmesh::io::detail {

namespace fs = std::filesystem;

std::size_t scalar_size(Scalar t) {
  switch (t) {
    case Scalar::int8: case Scalar::uint8: return 1;
    case Scalar::int16: case Scalar::uint16: return 2;
    case Scalar::int32: case Scalar::uint32: case Scalar::float32: return 4;
    case Scalar::int64: case Scalar::uint64: case Scalar::float64: return 8;
  }
  return 1;
}

const char* scalar_name(Scalar t) {
  switch (t) {
    case Scalar::int8: return "int8";
    case Scalar::uint8: return "uint8";
    case Scalar::int16: return "int16";
    case Scalar::uint16: return "uint16";
    case Scalar::int32: return "int32";
    case Scalar::uint32: return "uint32";
    case Scalar::int64: return "int64";
    case Scalar::uint64: return "uint64";
    case Scalar::float32: return "float32";
    case Scalar::float64: return "float64";
  }
  return "?";
}

bool scalar_is_float(Scalar t) { return t == Scalar::float32 || t == Scalar::float64; }

std::string where(const fs::path& p) { return p.string() + ": "; }

void fail(const fs::path& p, const std::string& reason) { throw InvalidInput(where(p) + reason); }

std::uintmax_t file_size_checked(const fs::path& p) {
  std::error_code ec;
  const auto st = fs::status(p, ec);
  if (ec || !fs::exists(st)) fail(p, "not found");
  if (!fs::is_regular_file(st)) fail(p, "not a regular file");
  const auto size = fs::file_size(p, ec);
  if (ec) fail(p, "cannot read its size (" + ec.message() + ")");
  return size;
}

std::vector<std::uint8_t> read_file(const fs::path& p) {
  const auto size = file_size_checked(p);
  check_allocation(static_cast<std::size_t>(size), where(p) + "reading the file");
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(size));
  std::ifstream in(p, std::ios::binary);
  if (!in) fail(p, "cannot be opened for reading");
  if (size && !in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(size)))
    fail(p, "read error");
  return bytes;
}

namespace {
// zlib counts bytes in uInt; feed inputs larger than 1 GiB in chunks.
constexpr std::size_t kChunk = std::size_t{1} << 30;

struct Inflater {
  z_stream zs{};
  explicit Inflater(const fs::path& file) {
    // 32 + MAX_WBITS: accept zlib and gzip headers alike (NRRD uses gzip, MetaImage zlib).
    if (inflateInit2(&zs, 32 + MAX_WBITS) != Z_OK) fail(file, "zlib initialisation failed");
  }
  ~Inflater() { inflateEnd(&zs); }
};
}  // namespace

std::vector<std::uint8_t> inflate_exact(const std::uint8_t* data, std::size_t size, std::size_t expected,
                                        const fs::path& file) {
  if (expected / kMaxDeflateRatio > size + kDeflateSlack)
    fail(file, std::to_string(size) + " compressed bytes cannot hold the " + std::to_string(expected) +
                   " bytes the header announces (deflate expands at most " + std::to_string(kMaxDeflateRatio) +
                   ":1; truncated)");
  std::vector<std::uint8_t> out(expected);
  Inflater inf(file);
  z_stream& zs = inf.zs;
  std::size_t in_pos = 0;       // input handed to zlib so far
  std::size_t out_given = 0;    // output space handed to zlib so far
  std::uint8_t probe[1];        // once `out` is full: detects data beyond the announced size
  bool probing = false;
  auto produced = [&]() { return probing ? expected : out_given - zs.avail_out; };
  while (true) {
    if (zs.avail_in == 0 && in_pos < size) {
      const std::size_t n = std::min(kChunk, size - in_pos);
      zs.next_in = const_cast<Bytef*>(data + in_pos);
      zs.avail_in = static_cast<uInt>(n);
      in_pos += n;
    }
    if (!probing && zs.avail_out == 0) {
      if (out_given < expected) {
        const std::size_t n = std::min(kChunk, expected - out_given);
        zs.next_out = out.data() + out_given;
        zs.avail_out = static_cast<uInt>(n);
        out_given += n;
      } else {
        probing = true;
        zs.next_out = probe;
        zs.avail_out = 1;
      }
    }
    const uInt before_out = zs.avail_out;
    const uInt before_in = zs.avail_in;
    const int rc = inflate(&zs, Z_NO_FLUSH);
    if (probing && zs.avail_out == 0)
      fail(file, "compressed data holds more than the " + std::to_string(expected) +
                     " bytes the header announces (over-long data)");
    if (rc == Z_STREAM_END) break;
    if (rc == Z_NEED_DICT || rc == Z_DATA_ERROR || rc == Z_MEM_ERROR || rc == Z_STREAM_ERROR)
      fail(file, std::string("corrupt compressed data (") + (zs.msg ? zs.msg : "zlib error") + ")");
    if (zs.avail_out == before_out && zs.avail_in == before_in && in_pos >= size)
      fail(file, "compressed data is truncated: " + std::to_string(produced()) + " of " +
                     std::to_string(expected) + " bytes" + (probing ? " and no end of stream" : ""));
  }
  if (produced() < expected)
    fail(file, "compressed data is truncated: " + std::to_string(produced()) + " of " + std::to_string(expected) +
                   " bytes");
  // Bytes after the end of the stream: allow whitespace only.
  const std::size_t consumed = in_pos - zs.avail_in;
  for (std::size_t n = consumed; n < size; ++n)
    if (!std::isspace(data[n]) && data[n] != 0)
      fail(file, std::to_string(size - consumed) + " unexpected bytes after the compressed data (over-long data)");
  return out;
}

std::vector<std::uint8_t> inflate_all(const std::uint8_t* data, std::size_t size, std::size_t limit,
                                      const fs::path& file) {
  std::vector<std::uint8_t> out;
  Inflater inf(file);
  z_stream& zs = inf.zs;
  std::size_t in_pos = 0;
  std::uint8_t buf[1 << 16];
  while (true) {
    if (zs.avail_in == 0 && in_pos < size) {
      const std::size_t n = std::min(kChunk, size - in_pos);
      zs.next_in = const_cast<Bytef*>(data + in_pos);
      zs.avail_in = static_cast<uInt>(n);
      in_pos += n;
    }
    zs.next_out = buf;
    zs.avail_out = sizeof buf;
    const int rc = inflate(&zs, Z_NO_FLUSH);
    const std::size_t got = sizeof buf - zs.avail_out;
    if (out.size() + got > limit)
      fail(file, "decompressed data exceeds " + std::to_string(limit >> 20) + " MiB (memory budget)");
    out.insert(out.end(), buf, buf + got);
    if (rc == Z_STREAM_END) break;
    if (rc != Z_OK && rc != Z_BUF_ERROR)
      fail(file, std::string("corrupt compressed data (") + (zs.msg ? zs.msg : "zlib error") + ")");
    if (got == 0 && zs.avail_in == 0 && in_pos >= size) fail(file, "compressed data is truncated");
  }
  return out;
}

namespace {
template <typename T>
void decode_int(const std::uint8_t* data, std::size_t count, bool swap, float* out) {
  if (!swap) {
    // Native byte order: a plain converting loop the compiler vectorises.
    for (std::size_t n = 0; n < count; ++n) {
      T v;
      std::memcpy(&v, data + n * sizeof(T), sizeof(T));
      out[n] = static_cast<float>(v);
    }
    return;
  }
  for (std::size_t n = 0; n < count; ++n) {
    std::uint8_t b[sizeof(T)];
    std::memcpy(b, data + n * sizeof(T), sizeof(T));
    if (swap) std::reverse(b, b + sizeof(T));
    T v;
    std::memcpy(&v, b, sizeof(T));
    out[n] = static_cast<float>(v);
  }
}

bool host_is_big_endian() {
  const std::uint16_t one = 1;
  std::uint8_t b;
  std::memcpy(&b, &one, 1);
  return b == 0;
}
}  // namespace

void decode_samples(const std::uint8_t* data, std::size_t count, Scalar t, bool big_endian, float* out,
                    const fs::path& file) {
  const bool swap = big_endian != host_is_big_endian();
  switch (t) {
    case Scalar::int8: decode_int<std::int8_t>(data, count, false, out); break;
    case Scalar::uint8: decode_int<std::uint8_t>(data, count, false, out); break;
    case Scalar::int16: decode_int<std::int16_t>(data, count, swap, out); break;
    case Scalar::uint16: decode_int<std::uint16_t>(data, count, swap, out); break;
    case Scalar::int32: decode_int<std::int32_t>(data, count, swap, out); break;
    case Scalar::uint32: decode_int<std::uint32_t>(data, count, swap, out); break;
    case Scalar::int64: decode_int<std::int64_t>(data, count, swap, out); break;
    case Scalar::uint64: decode_int<std::uint64_t>(data, count, swap, out); break;
    case Scalar::float32: decode_int<float>(data, count, swap, out); break;
    case Scalar::float64: {
      for (std::size_t n = 0; n < count; ++n) {
        std::uint8_t b[8];
        std::memcpy(b, data + n * 8, 8);
        if (swap) std::reverse(b, b + 8);
        double v;
        std::memcpy(&v, b, 8);
        if (std::isfinite(v) && !fits_float(v))
          fail(file, "sample " + std::to_string(n) + " (" + num(v) + ") is outside the float range");
        out[n] = static_cast<float>(v);
      }
      break;
    }
  }
  if (scalar_is_float(t))
    for (std::size_t n = 0; n < count; ++n)
      if (!std::isfinite(out[n]))
        fail(file, "sample " + std::to_string(n) + " is " + (std::isnan(out[n]) ? "NaN" : "infinite") +
                       " (a float volume must hold finite values)");
}

std::size_t checked_voxel_count(const std::array<long long, 3>& dims, std::size_t extra_bytes_per_sample,
                                const fs::path& file) {
  for (int a = 0; a < 3; ++a)
    if (dims[a] < 1) fail(file, "dimension " + std::to_string(a) + " is " + std::to_string(dims[a]) + " (must be >= 1)");
  for (int a = 0; a < 3; ++a)
    if (dims[a] > std::numeric_limits<int>::max())
      fail(file, "dimension " + std::to_string(a) + " is " + std::to_string(dims[a]) + " (too large)");
  std::size_t count = saturating_mul(saturating_mul(static_cast<std::size_t>(dims[0]), static_cast<std::size_t>(dims[1])),
                                     static_cast<std::size_t>(dims[2]));
  std::ostringstream what;
  what << where(file) << "volume of " << dims[0] << "x" << dims[1] << "x" << dims[2] << " samples";
  check_allocation(saturating_mul(count, sizeof(float) + extra_bytes_per_sample), what.str());
  return count;
}

void set_geometry(Grid& grid, const Eigen::Matrix3d& d, const Eigen::Vector3d& origin, const fs::path& file) {
  if (!d.allFinite()) fail(file, "axis directions are not finite");
  if (!origin.allFinite()) fail(file, "origin is not finite");
  Eigen::Matrix3d axes;
  double sp[3];
  for (int c = 0; c < 3; ++c) {
    sp[c] = d.col(c).norm();
    if (!(sp[c] > 0.0)) fail(file, "axis " + std::to_string(c) + " has zero spacing");
    axes.col(c) = d.col(c) / sp[c];
  }
  for (int a = 0; a < 3; ++a)
    for (int b = a + 1; b < 3; ++b) {
      const double cosang = std::abs(axes.col(a).dot(axes.col(b)));
      if (cosang > 1e-4) {
        std::ostringstream s;
        s << "axes " << a << " and " << b << " are not orthogonal (angle "
          << std::acos(std::min(1.0, cosang)) * 180.0 / M_PI
          << " deg): sheared grids are not supported, resample the volume first";
        fail(file, s.str());
      }
    }
  // Remove rounding noise so that Grid::validate()'s orthonormality check is exact enough.
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(axes, Eigen::ComputeFullU | Eigen::ComputeFullV);
  axes = svd.matrixU() * svd.matrixV().transpose();
  grid.axes = axes;
  grid.origin_lps_mm = origin;
  grid.spacing_x_mm = sp[0];
  grid.spacing_y_mm = sp[1];
  grid.slice_z_mm.resize(static_cast<std::size_t>(grid.nz));
  for (int k = 0; k < grid.nz; ++k) grid.slice_z_mm[static_cast<std::size_t>(k)] = k * sp[2];
}

void decide_unit(Volume& volume, UnitHint hint, const std::string& hint_reason, const ReadVolumeParams& params,
                 ReadVolumeReport& report) {
  float lo = std::numeric_limits<float>::infinity();
  for (float v : volume.values) lo = std::min(lo, v);
  if (params.unit != UnitOverride::automatic) {
    volume.unit = params.unit == UnitOverride::hounsfield ? ValueUnit::hounsfield : ValueUnit::raw;
    report.unit_reason = "override";
    return;
  }
  if (hint != UnitHint::unknown) {
    volume.unit = hint == UnitHint::hounsfield ? ValueUnit::hounsfield : ValueUnit::raw;
    report.unit_reason = hint_reason;
    if (volume.unit == ValueUnit::hounsfield && lo > -500.0f)
      report.warnings.push_back("values do not look like HU: minimum " + std::to_string(lo) +
                                " is above -500 (no air)");
    return;
  }
  // CT in HU always contains air (about -1000) or padding below it; -500 separates
  // that from non-negative scanner / display units with a wide margin.
  volume.unit = lo <= -500.0f ? ValueUnit::hounsfield : ValueUnit::raw;
  report.unit_reason = "value range";
  if (volume.unit == ValueUnit::raw)
    report.warnings.push_back("values do not look like HU (minimum " + std::to_string(lo) +
                              ", no air near -1000): marked raw; thresholds are in file units");
}

bool read_line(std::istream& in, std::string& line, std::size_t max_len, const fs::path& file) {
  line.clear();
  std::istream::sentry ok(in, true);
  if (!ok) return false;
  std::streambuf* sb = in.rdbuf();
  while (true) {
    const int c = sb->sbumpc();
    if (c == std::char_traits<char>::eof()) {
      in.setstate(std::ios::eofbit);
      if (line.empty()) in.setstate(std::ios::failbit);
      return !line.empty();
    }
    if (c == '\n') return true;
    line.push_back(static_cast<char>(c));
    if (line.size() > max_len) fail(file, "header line longer than " + std::to_string(max_len) + " bytes (not a text header)");
  }
}

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string trim(const std::string& s) {
  std::size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return s.substr(a, b - a);
}

double parse_double(const std::string& s, const fs::path& file, const std::string& field) {
  const std::string t = trim(s);
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(t.c_str(), &end);
  if (t.empty() || end != t.c_str() + t.size() || errno == ERANGE)
    fail(file, field + ": '" + t + "' is not a number");
  return v;
}

long long parse_int(const std::string& s, const fs::path& file, const std::string& field) {
  const std::string t = trim(s);
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(t.c_str(), &end, 10);
  if (t.empty() || end != t.c_str() + t.size() || errno == ERANGE)
    fail(file, field + ": '" + t + "' is not an integer");
  return v;
}

std::vector<std::string> split_ws(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  std::string w;
  while (in >> w) out.push_back(w);
  return out;
}

}  // namespace ctmesh::io::detail
