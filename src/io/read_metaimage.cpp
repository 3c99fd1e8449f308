// MetaImage reader (.mha with ElementDataFile = LOCAL, .mhd + data file), after the
// MetaIO format (ITK / VTK): "Key = Value" lines, ElementDataFile last. Geometry
// is in LPS (ITK convention); TransformMatrix lists the direction of axis 0, then
// axis 1, then axis 2 (ITK MetaImageIO: direction of axis ii = entries ii*N .. ii*N+N-1).

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>

#include "core/errors.h"
#include "io/io_detail.h"

namespace ctmesh::io::detail {

namespace fs = std::filesystem;

namespace {

Scalar meta_type(const std::string& t, const fs::path& file) {
  static const std::map<std::string, Scalar> types = {
      {"MET_CHAR", Scalar::int8},     {"MET_UCHAR", Scalar::uint8},       {"MET_SHORT", Scalar::int16},
      {"MET_USHORT", Scalar::uint16}, {"MET_INT", Scalar::int32},         {"MET_UINT", Scalar::uint32},
      {"MET_LONG", Scalar::int32},    {"MET_ULONG", Scalar::uint32},      {"MET_LONG_LONG", Scalar::int64},
      {"MET_ULONG_LONG", Scalar::uint64}, {"MET_FLOAT", Scalar::float32}, {"MET_DOUBLE", Scalar::float64}};
  const auto it = types.find(t);
  if (it == types.end()) fail(file, "unknown MetaImage ElementType '" + t + "'");
  return it->second;
}

bool meta_bool(const std::string& v) {
  const std::string l = lower(trim(v));
  return l == "true" || l == "1" || l == "yes";
}

std::vector<double> numbers(const std::string& v, std::size_t n, const fs::path& file, const std::string& key) {
  const auto w = split_ws(v);
  if (w.size() != n)
    fail(file, key + " has " + std::to_string(w.size()) + " values, expected " + std::to_string(n));
  std::vector<double> out;
  for (const auto& s : w) out.push_back(parse_double(s, file, key));
  return out;
}

}  // namespace

Partial read_metaimage(const fs::path& file) {
  const auto file_size = file_size_checked(file);
  std::ifstream in(file, std::ios::binary);
  if (!in) fail(file, "cannot be opened for reading");
  std::map<std::string, std::string> f;
  std::string line;
  std::size_t header_bytes = 0;
  bool have_data_file = false;
  while (read_line(in, line, kMaxLine, file)) {
    header_bytes += line.size() + 1;
    if (header_bytes > (std::size_t{1} << 20)) fail(file, "MetaImage header longer than 1 MiB (no ElementDataFile)");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (trim(line).empty()) continue;
    const auto eq = line.find('=');
    if (eq == std::string::npos) fail(file, "malformed MetaImage header line '" + line.substr(0, 80) + "'");
    const std::string key = trim(line.substr(0, eq));
    f[key] = trim(line.substr(eq + 1));
    if (key == "ElementDataFile") {
      have_data_file = true;
      break;
    }
  }
  if (!have_data_file) fail(file, "MetaImage header has no ElementDataFile line");
  auto need = [&](const char* k) -> const std::string& {
    const auto it = f.find(k);
    if (it == f.end()) fail(file, std::string("MetaImage header has no ") + k);
    return it->second;
  };
  if (f.count("ObjectType") && lower(f["ObjectType"]) != "image")
    fail(file, "MetaImage ObjectType '" + f["ObjectType"] + "' is not Image");
  const long long ndims = parse_int(need("NDims"), file, "NDims");
  if (ndims != 2 && ndims != 3) fail(file, "NDims " + std::to_string(ndims) + " is not supported (expected 3)");
  const auto n = static_cast<std::size_t>(ndims);
  const auto dsz = numbers(need("DimSize"), n, file, "DimSize");
  std::array<long long, 3> dims{1, 1, 1};
  for (std::size_t a = 0; a < n; ++a) {
    if (dsz[a] != std::floor(dsz[a])) fail(file, "DimSize must be integers");
    if (!(std::abs(dsz[a]) <= static_cast<double>(std::numeric_limits<int>::max())))
      fail(file, "DimSize " + num(dsz[a]) + " is out of range");
    dims[a] = static_cast<long long>(dsz[a]);
  }
  if (f.count("ElementNumberOfChannels") && parse_int(f["ElementNumberOfChannels"], file, "ElementNumberOfChannels") != 1)
    fail(file, "MetaImage with several channels per voxel is not a scalar volume");
  const Scalar type = meta_type(trim(need("ElementType")), file);

  Partial r;
  r.report.format = "metaimage";
  r.report.stored_type = scalar_name(type);
  r.report.declared_space = "LPS (MetaImage/ITK convention)";
  std::vector<double> spacing(n, 1.0);
  if (f.count("ElementSpacing")) spacing = numbers(f["ElementSpacing"], n, file, "ElementSpacing");
  else if (f.count("ElementSize")) spacing = numbers(f["ElementSize"], n, file, "ElementSize");
  else r.report.warnings.push_back("no ElementSpacing: 1 mm voxels assumed");
  std::vector<double> offset(n, 0.0);
  for (const char* k : {"Offset", "Position", "Origin"})
    if (f.count(k)) {
      offset = numbers(f[k], n, file, k);
      break;
    }
  Eigen::Matrix3d dir = Eigen::Matrix3d::Identity();
  for (const char* k : {"TransformMatrix", "Rotation", "Orientation"})
    if (f.count(k)) {
      const auto m = numbers(f[k], n * n, file, k);
      for (std::size_t a = 0; a < n; ++a)
        for (std::size_t c = 0; c < n; ++c) dir(static_cast<int>(c), static_cast<int>(a)) = m[a * n + c];
      break;
    }
  Eigen::Matrix3d d;
  for (int a = 0; a < 3; ++a) d.col(a) = dir.col(a) * (static_cast<std::size_t>(a) < n ? spacing[static_cast<std::size_t>(a)] : 1.0);
  for (int a = 0; a < 3; ++a)
    if (static_cast<std::size_t>(a) < n && spacing[static_cast<std::size_t>(a)] < 0) fail(file, "negative ElementSpacing");
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  for (std::size_t a = 0; a < n; ++a) origin[static_cast<int>(a)] = offset[a];

  Grid& g = r.volume.grid;
  g.nx = static_cast<int>(std::min<long long>(dims[0], 1LL << 30));
  g.ny = static_cast<int>(std::min<long long>(dims[1], 1LL << 30));
  g.nz = static_cast<int>(std::min<long long>(dims[2], 1LL << 30));
  const std::size_t count = checked_voxel_count(dims, scalar_size(type), file);
  set_geometry(g, d, origin, file);

  bool big_endian = false;
  if (f.count("BinaryDataByteOrderMSB")) big_endian = meta_bool(f["BinaryDataByteOrderMSB"]);
  else if (f.count("ElementByteOrderMSB")) big_endian = meta_bool(f["ElementByteOrderMSB"]);
  const bool compressed = f.count("CompressedData") && meta_bool(f["CompressedData"]);
  if (f.count("BinaryData") && !meta_bool(f["BinaryData"])) fail(file, "ASCII MetaImage data (BinaryData = False) is not supported");
  r.report.encoding = compressed ? "zlib" : "raw";

  const std::string data_name = f["ElementDataFile"];
  fs::path data_path = file;
  std::uintmax_t data_size = file_size;
  std::size_t data_offset = header_bytes;
  if (lower(data_name) == "local") {
    r.report.files_read = 1;
  } else {
    if (lower(data_name) == "list" || split_ws(data_name).size() > 1 || data_name.find('%') != std::string::npos)
      fail(file, "multi-file MetaImage data (ElementDataFile = " + data_name + ") is not supported");
    data_path = fs::path(data_name);
    if (data_path.is_relative()) data_path = file.parent_path() / data_path;
    std::error_code ec;
    if (!fs::exists(data_path, ec)) fail(file, "data file " + data_path.string() + " not found");
    data_size = file_size_checked(data_path);
    data_offset = 0;
    r.report.files_read = 2;
  }
  const std::size_t raw_bytes = count * scalar_size(type);
  if (f.count("HeaderSize")) {
    const long long hs = parse_int(f["HeaderSize"], file, "HeaderSize");
    if (hs == -1) {
      if (compressed) fail(file, "HeaderSize = -1 with compressed data");
      if (data_size < raw_bytes) fail(data_path, "fewer data bytes than DimSize announces (truncated)");
      data_offset = static_cast<std::size_t>(data_size - raw_bytes);
    } else if (hs >= 0) {
      data_offset += static_cast<std::size_t>(hs);
    } else {
      fail(file, "invalid HeaderSize");
    }
  }
  if (data_offset > data_size) fail(data_path, "data offset beyond the end of the file (truncated)");
  std::size_t avail = static_cast<std::size_t>(data_size - data_offset);
  if (compressed && f.count("CompressedDataSize")) {
    const long long cs = parse_int(f["CompressedDataSize"], file, "CompressedDataSize");
    if (cs <= 0) fail(file, "invalid CompressedDataSize");
    if (static_cast<std::size_t>(cs) > avail)
      fail(data_path, "holds " + std::to_string(avail) + " compressed bytes, fewer than CompressedDataSize " +
                          std::to_string(cs) + " (truncated)");
    if (static_cast<std::size_t>(cs) < avail)
      fail(data_path, "holds " + std::to_string(avail) + " compressed bytes, more than CompressedDataSize " +
                          std::to_string(cs) + " (over-long data)");
  }
  if (!compressed) {
    if (avail < raw_bytes)
      fail(data_path, "holds " + std::to_string(avail) + " data bytes, fewer than the " + std::to_string(raw_bytes) +
                          " DimSize x ElementType announce (truncated)");
    if (avail > raw_bytes)
      fail(data_path, "holds " + std::to_string(avail) + " data bytes, more than the " + std::to_string(raw_bytes) +
                          " DimSize x ElementType announce (over-long data)");
  }
  std::ifstream din(data_path, std::ios::binary);
  if (!din) fail(data_path, "cannot be opened for reading");
  din.seekg(static_cast<std::streamoff>(data_offset));
  std::vector<std::uint8_t> bytes(avail);
  if (avail && !din.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(avail)))
    fail(data_path, "read error");
  if (compressed) {
    if (bytes.empty()) fail(data_path, "no compressed data (truncated)");
    bytes = inflate_exact(bytes.data(), bytes.size(), raw_bytes, data_path);
  }
  r.volume.values.resize(count);
  decode_samples(bytes.data(), count, type, big_endian, r.volume.values.data(), data_path);
  return r;
}

}  // namespace ctmesh::io::detail
