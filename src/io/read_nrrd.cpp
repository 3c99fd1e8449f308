// NRRD reader (attached .nrrd and detached .nhdr), after the NRRD0004/0005 format
// definition: header lines up to the first blank line, "field: value" lines,
// "key:=value" pairs, '#' comments; data attached after the blank line or in
// "data file". The first size varies fastest, as in core's linear index.

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include "core/errors.h"
#include "io/io_detail.h"

namespace ctmesh::io::detail {

namespace fs = std::filesystem;

namespace {

Scalar parse_type(const std::string& raw, const fs::path& file) {
  const std::string t = lower(trim(raw));
  static const std::map<std::string, Scalar> types = {
      {"signed char", Scalar::int8}, {"int8", Scalar::int8}, {"int8_t", Scalar::int8},
      {"uchar", Scalar::uint8}, {"unsigned char", Scalar::uint8}, {"uint8", Scalar::uint8}, {"uint8_t", Scalar::uint8},
      {"short", Scalar::int16}, {"short int", Scalar::int16}, {"signed short", Scalar::int16},
      {"signed short int", Scalar::int16}, {"int16", Scalar::int16}, {"int16_t", Scalar::int16},
      {"ushort", Scalar::uint16}, {"unsigned short", Scalar::uint16}, {"unsigned short int", Scalar::uint16},
      {"uint16", Scalar::uint16}, {"uint16_t", Scalar::uint16},
      {"int", Scalar::int32}, {"signed int", Scalar::int32}, {"int32", Scalar::int32}, {"int32_t", Scalar::int32},
      {"uint", Scalar::uint32}, {"unsigned int", Scalar::uint32}, {"uint32", Scalar::uint32}, {"uint32_t", Scalar::uint32},
      {"longlong", Scalar::int64}, {"long long", Scalar::int64}, {"long long int", Scalar::int64},
      {"signed long long", Scalar::int64}, {"signed long long int", Scalar::int64}, {"int64", Scalar::int64},
      {"int64_t", Scalar::int64},
      {"ulonglong", Scalar::uint64}, {"unsigned long long", Scalar::uint64}, {"unsigned long long int", Scalar::uint64},
      {"uint64", Scalar::uint64}, {"uint64_t", Scalar::uint64},
      {"float", Scalar::float32}, {"double", Scalar::float64}};
  const auto it = types.find(t);
  if (it == types.end()) fail(file, "unknown NRRD type '" + trim(raw) + "'");
  return it->second;
}

/// Parses "(x,y,z) (x,y,z) none ..." into vectors; "none" gives an empty vector.
std::vector<std::vector<double>> parse_vectors(const std::string& s, const fs::path& file, const std::string& field) {
  std::vector<std::vector<double>> out;
  std::size_t p = 0;
  while (p < s.size()) {
    while (p < s.size() && std::isspace(static_cast<unsigned char>(s[p]))) ++p;
    if (p >= s.size()) break;
    if (s[p] == '(') {
      const auto close = s.find(')', p);
      if (close == std::string::npos) fail(file, field + ": missing ')'");
      std::vector<double> v;
      std::stringstream parts(s.substr(p + 1, close - p - 1));
      std::string part;
      while (std::getline(parts, part, ',')) {
        const std::string t = lower(trim(part));
        v.push_back(t == "nan" ? std::nan("") : parse_double(t, file, field));
      }
      out.push_back(v);
      p = close + 1;
    } else {
      const auto end = s.find_first_of(" \t", p);
      const std::string word = lower(s.substr(p, end == std::string::npos ? std::string::npos : end - p));
      if (word != "none") fail(file, field + ": expected '(x,y,z)' or 'none', got '" + word + "'");
      out.emplace_back();
      p = end == std::string::npos ? s.size() : end;
    }
  }
  return out;
}

/// Space name -> matrix taking file coordinates to LPS; `known` false for frames with no patient meaning.
Eigen::Matrix3d space_to_lps(const std::string& raw, bool* known, const fs::path& file) {
  const std::string s = lower(trim(raw));
  *known = true;
  if (s == "left-posterior-superior" || s == "lps") return Eigen::Matrix3d::Identity();
  if (s == "right-anterior-superior" || s == "ras") return Eigen::Vector3d(-1, -1, 1).asDiagonal();
  if (s == "left-anterior-superior" || s == "las") return Eigen::Vector3d(1, -1, 1).asDiagonal();
  if (s == "scanner-xyz" || s == "3d-right-handed" || s == "3d-left-handed") {
    *known = false;
    return Eigen::Matrix3d::Identity();
  }
  fail(file, "unsupported NRRD space '" + trim(raw) + "' (expected a 3-D space such as left-posterior-superior)");
}

}  // namespace

Partial read_nrrd(const fs::path& file) {
  const auto file_size = file_size_checked(file);
  std::ifstream in(file, std::ios::binary);
  if (!in) fail(file, "cannot be opened for reading");

  std::string line;
  if (!read_line(in, line, kMaxLine, file) || line.rfind("NRRD000", 0) != 0) fail(file, "not an NRRD file (no NRRD000x magic)");
  std::map<std::string, std::string> fields;
  std::map<std::string, std::string> keys;
  std::vector<std::string> list_files;
  bool in_list = false;
  std::size_t header_bytes = line.size() + 1;
  constexpr std::size_t kMaxHeader = std::size_t{4} << 20;  // a header is text: a few KiB in practice
  while (read_line(in, line, kMaxLine, file)) {
    header_bytes += line.size() + 1;
    if (header_bytes > kMaxHeader) fail(file, "header is longer than 4 MiB (no blank line ends it)");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (in_list) {
      if (trim(line).empty()) break;
      list_files.push_back(trim(line));
      continue;
    }
    if (line.empty()) break;
    if (line[0] == '#') continue;
    const auto kv = line.find(":=");
    const auto colon = line.find(": ");
    if (kv != std::string::npos && (colon == std::string::npos || kv < colon)) {
      keys[trim(line.substr(0, kv))] = line.substr(kv + 2);
      continue;
    }
    if (colon == std::string::npos) fail(file, "malformed header line '" + line + "'");
    std::string name = lower(trim(line.substr(0, colon)));
    if (name == "datafile") name = "data file";
    if (name == "lineskip") name = "line skip";
    if (name == "byteskip") name = "byte skip";
    fields[name] = trim(line.substr(colon + 2));
    if (name == "data file" && lower(split_ws(fields[name]).empty() ? "" : split_ws(fields[name])[0]) == "list")
      in_list = true;
  }
  const bool attached = fields.find("data file") == fields.end();
  const std::size_t data_start = attached ? header_bytes : 0;
  if (attached && !in) {
    // getline hit EOF before the blank line: attached data missing.
    in.clear();
  }

  auto need = [&](const char* name) -> const std::string& {
    const auto it = fields.find(name);
    if (it == fields.end()) fail(file, std::string("NRRD header has no '") + name + "' field");
    return it->second;
  };

  Partial r;
  r.report.format = attached ? "nrrd" : "nhdr";
  const Scalar type = parse_type(need("type"), file);
  r.report.stored_type = scalar_name(type);
  const long long dim = parse_int(need("dimension"), file, "dimension");
  if (dim != 2 && dim != 3)
    fail(file, "dimension " + std::to_string(dim) + " is not supported (a scalar volume has dimension 3)");
  const auto size_words = split_ws(need("sizes"));
  if (static_cast<long long>(size_words.size()) != dim)
    fail(file, "'sizes' has " + std::to_string(size_words.size()) + " entries for dimension " + std::to_string(dim));
  std::array<long long, 3> dims{1, 1, 1};
  for (long long a = 0; a < dim; ++a) dims[static_cast<std::size_t>(a)] = parse_int(size_words[static_cast<std::size_t>(a)], file, "sizes");

  std::string encoding = "raw";
  if (fields.count("encoding")) encoding = lower(fields["encoding"]);
  if (encoding == "gz") encoding = "gzip";
  if (encoding == "txt" || encoding == "text") encoding = "ascii";
  if (encoding != "raw" && encoding != "gzip" && encoding != "ascii" && encoding != "hex") {
    if (encoding == "bz2" || encoding == "bzip2") fail(file, "NRRD encoding bzip2 is not supported (use raw or gzip)");
    fail(file, "unknown NRRD encoding '" + encoding + "'");
  }
  r.report.encoding = encoding;
  bool big_endian = false;
  if (scalar_size(type) > 1 && encoding != "ascii") {
    if (!fields.count("endian")) fail(file, "NRRD header has no 'endian' field (needed for multi-byte types)");
    const std::string e = lower(fields["endian"]);
    if (e == "big") big_endian = true;
    else if (e != "little") fail(file, "unknown endian '" + fields["endian"] + "'");
  }

  // Geometry.
  Eigen::Matrix3d to_lps = Eigen::Matrix3d::Identity();
  bool space_known = false;
  if (fields.count("space")) {
    to_lps = space_to_lps(fields["space"], &space_known, file);
    r.report.declared_space = fields["space"];
  } else if (fields.count("space dimension")) {
    if (parse_int(fields["space dimension"], file, "space dimension") != 3)
      fail(file, "space dimension must be 3");
    r.report.declared_space = "none (space dimension 3)";
  } else {
    r.report.declared_space = "none";
  }
  double unit_scale = 1.0;
  if (fields.count("space units")) {
    std::string u = fields["space units"];
    u.erase(std::remove(u.begin(), u.end(), '"'), u.end());
    const auto words = split_ws(lower(u));
    for (const auto& w : words)
      if (w != words[0]) fail(file, "space units differ between axes");
    if (!words.empty()) {
      if (words[0] == "mm" || words[0] == "millimeter" || words[0] == "millimeters") unit_scale = 1.0;
      else if (words[0] == "cm") unit_scale = 10.0;
      else if (words[0] == "m") unit_scale = 1000.0;
      else if (words[0] == "um" || words[0] == "micron") unit_scale = 1e-3;
      else fail(file, "unsupported space units '" + words[0] + "'");
    }
  }
  Eigen::Matrix3d dirs = Eigen::Matrix3d::Identity();
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  if (fields.count("space directions")) {
    const auto v = parse_vectors(fields["space directions"], file, "space directions");
    if (static_cast<long long>(v.size()) != dim)
      fail(file, "'space directions' has " + std::to_string(v.size()) + " entries for dimension " + std::to_string(dim));
    for (long long a = 0; a < dim; ++a) {
      const auto& d = v[static_cast<std::size_t>(a)];
      if (d.size() != 3) fail(file, "space direction " + std::to_string(a) + " must have 3 components (or a non-spatial axis)");
      dirs.col(a) = Eigen::Vector3d(d[0], d[1], d[2]) * unit_scale;
    }
    if (dim == 2) {
      dirs.col(2) = dirs.col(0).cross(dirs.col(1)).normalized();
    }
    if (!fields.count("space") && !fields.count("space dimension")) fail(file, "'space directions' without 'space'");
    if (!space_known && fields.count("space"))
      r.report.warnings.push_back("NRRD space '" + fields["space"] + "' has no patient orientation: treated as LPS");
    else if (!fields.count("space"))
      r.report.warnings.push_back("no patient orientation in the file ('space dimension' only): treated as LPS");
  } else if (fields.count("spacings")) {
    const auto w = split_ws(fields["spacings"]);
    if (static_cast<long long>(w.size()) != dim) fail(file, "'spacings' has " + std::to_string(w.size()) + " entries");
    for (long long a = 0; a < dim; ++a) {
      const std::string t = lower(w[static_cast<std::size_t>(a)]);
      const double s = t == "nan" ? 1.0 : parse_double(t, file, "spacings");
      if (t == "nan") r.report.warnings.push_back("spacing of axis " + std::to_string(a) + " unknown: 1 mm assumed");
      dirs(a, a) = std::abs(s);
      if (s < 0) dirs(a, a) = -std::abs(s);
    }
    r.report.warnings.push_back("no patient orientation in the file (only 'spacings'): treated as LPS");
  } else {
    r.report.warnings.push_back("no spacing in the file: 1 mm voxels and LPS orientation assumed");
  }
  if (fields.count("space origin")) {
    const auto v = parse_vectors(fields["space origin"], file, "space origin");
    if (v.size() != 1 || v[0].size() != 3) fail(file, "'space origin' must be one vector (x,y,z)");
    origin = Eigen::Vector3d(v[0][0], v[0][1], v[0][2]) * unit_scale;
  }
  dirs = to_lps * dirs;
  origin = to_lps * origin;

  Grid& g = r.volume.grid;
  g.nx = static_cast<int>(std::min<long long>(dims[0], 1LL << 30));
  g.ny = static_cast<int>(std::min<long long>(dims[1], 1LL << 30));
  g.nz = static_cast<int>(std::min<long long>(dims[2], 1LL << 30));
  const std::size_t count = checked_voxel_count(dims, encoding == "raw" || encoding == "gzip" ? scalar_size(type) : 0, file);
  set_geometry(g, dirs, origin, file);

  // ctmesh keys written by write_nrrd().
  if (keys.count("ctmesh_slice_z_mm")) {
    const auto w = split_ws(keys["ctmesh_slice_z_mm"]);
    if (static_cast<long long>(w.size()) != dims[2])
      fail(file, "ctmesh_slice_z_mm has " + std::to_string(w.size()) + " positions for " + std::to_string(dims[2]) + " slices");
    for (std::size_t k = 0; k < w.size(); ++k) g.slice_z_mm[k] = parse_double(w[k], file, "ctmesh_slice_z_mm");
    if (g.slice_z_mm[0] != 0.0) fail(file, "ctmesh_slice_z_mm must start at 0");
    for (std::size_t k = 1; k < w.size(); ++k)
      if (!(g.slice_z_mm[k] > g.slice_z_mm[k - 1])) fail(file, "ctmesh_slice_z_mm must be strictly increasing");
  }
  if (keys.count("ctmesh_unit")) {
    const std::string u = lower(trim(keys["ctmesh_unit"]));
    if (u == "hounsfield" || u == "hu") r.unit_hint = UnitHint::hounsfield;
    else if (u == "raw" || u == "label") r.unit_hint = UnitHint::raw;
    r.unit_reason = "file key ctmesh_unit";
  }

  // Data source.
  fs::path data_path = file;
  std::uintmax_t data_size = file_size;
  std::size_t offset = data_start;
  if (!attached) {
    if (split_ws(fields["data file"]).empty()) fail(file, "'data file' names no file");
    if (!list_files.empty() || lower(split_ws(fields["data file"])[0]) == "list")
      fail(file, "multi-file NRRD data (data file: LIST) is not supported");
    if (split_ws(fields["data file"]).size() > 1)
      fail(file, "multi-file NRRD data (data file with a format and range) is not supported");
    data_path = fs::path(fields["data file"]);
    if (data_path.is_relative()) data_path = file.parent_path() / data_path;
    {
      std::error_code ec;
      if (!fs::exists(data_path, ec)) fail(file, "data file " + data_path.string() + " not found");
    }
    data_size = file_size_checked(data_path);
    offset = 0;
    r.report.files_read = 2;
  } else {
    r.report.files_read = 1;
    if (header_bytes > file_size) fail(file, "no data after the header (truncated)");
  }
  std::ifstream din(data_path, std::ios::binary);
  if (!din) fail(data_path, "cannot be opened for reading");
  din.seekg(static_cast<std::streamoff>(offset));
  long long line_skip = fields.count("line skip") ? parse_int(fields["line skip"], file, "line skip") : 0;
  for (long long n = 0; n < line_skip; ++n) {
    std::string skipped;
    if (!std::getline(din, skipped)) fail(data_path, "fewer lines than 'line skip' (truncated)");
  }
  offset = static_cast<std::size_t>(din.tellg());
  long long byte_skip = fields.count("byte skip") ? parse_int(fields["byte skip"], file, "byte skip") : 0;
  const std::size_t raw_bytes = count * scalar_size(type);
  if (byte_skip == -1) {
    if (encoding != "raw") fail(file, "'byte skip: -1' is only allowed with raw encoding");
    if (data_size < raw_bytes) fail(data_path, "holds " + std::to_string(data_size) + " bytes, fewer than the " +
                                                   std::to_string(raw_bytes) + " the header announces (truncated)");
    offset = static_cast<std::size_t>(data_size - raw_bytes);
  } else if (byte_skip < -1) {
    fail(file, "invalid byte skip " + std::to_string(byte_skip));
  } else {
    offset += static_cast<std::size_t>(byte_skip);
  }
  if (offset > data_size) fail(data_path, "data offset is beyond the end of the file (truncated)");
  const std::size_t avail = static_cast<std::size_t>(data_size - offset);
  din.seekg(static_cast<std::streamoff>(offset));

  // Sizes announced by the header against the bytes present, before anything is allocated:
  // raw data is exact; deflate expands at most kMaxDeflateRatio:1; an ascii sample takes at
  // least one character plus a separator, a hex byte two digits.
  if (encoding == "gzip" && raw_bytes / kMaxDeflateRatio > avail + kDeflateSlack)
    fail(data_path, "holds " + std::to_string(avail) + " compressed bytes, too few for the " + std::to_string(raw_bytes) +
                        " bytes the header announces (truncated)");
  if (encoding == "ascii" && count > avail / 2 + 1)
    fail(data_path, "holds " + std::to_string(avail) + " bytes of ascii data, too few for the " + std::to_string(count) +
                        " samples the header announces (truncated)");
  if (encoding == "hex" && raw_bytes > avail / 2)
    fail(data_path, "holds " + std::to_string(avail) + " bytes of hex data, too few for the " + std::to_string(raw_bytes) +
                        " bytes the header announces (truncated)");
  if (encoding == "raw" && avail != raw_bytes)
    fail(data_path, "holds " + std::to_string(avail) + " data bytes, " + (avail < raw_bytes ? "fewer" : "more") +
                        " than the " + std::to_string(raw_bytes) + " the header announces (" + std::to_string(dims[0]) +
                        "x" + std::to_string(dims[1]) + "x" + std::to_string(dims[2]) + " " + scalar_name(type) +
                        (avail < raw_bytes ? "; truncated)" : "; over-long data)"));
  r.volume.values.resize(count);
  if (encoding == "raw") {
    // Decode in slabs to keep the extra buffer small.
    constexpr std::size_t kSlab = std::size_t{1} << 24;
    std::vector<std::uint8_t> buf;
    const std::size_t per = std::max<std::size_t>(1, kSlab / scalar_size(type));
    for (std::size_t done = 0; done < count; done += per) {
      const std::size_t n = std::min(per, count - done);
      buf.resize(n * scalar_size(type));
      if (!din.read(reinterpret_cast<char*>(buf.data()), static_cast<std::streamsize>(buf.size())))
        fail(data_path, "read error");
      decode_samples(buf.data(), n, type, big_endian, r.volume.values.data() + done, data_path);
    }
  } else if (encoding == "gzip") {
    std::vector<std::uint8_t> packed(avail);
    if (avail && !din.read(reinterpret_cast<char*>(packed.data()), static_cast<std::streamsize>(avail)))
      fail(data_path, "read error");
    if (packed.empty()) fail(data_path, "no compressed data (truncated)");
    const auto bytes = inflate_exact(packed.data(), packed.size(), raw_bytes, data_path);
    packed.clear();
    packed.shrink_to_fit();
    decode_samples(bytes.data(), count, type, big_endian, r.volume.values.data(), data_path);
  } else {
    // ascii / hex
    std::string text(avail, '\0');
    if (avail && !din.read(&text[0], static_cast<std::streamsize>(avail))) fail(data_path, "read error");
    std::size_t n = 0;
    if (encoding == "ascii") {
      const char* p = text.c_str();
      const char* end = p + text.size();
      while (p < end) {
        while (p < end && (std::isspace(static_cast<unsigned char>(*p)) || *p == ',')) ++p;
        if (p >= end) break;
        char* q = nullptr;
        const double v = std::strtod(p, &q);
        if (q == p) fail(data_path, "ascii data: '" + std::string(p, std::min<std::size_t>(12, end - p)) + "' is not a number");
        if (n >= count) fail(data_path, "ascii data holds more than the " + std::to_string(count) + " samples announced (over-long data)");
        if (!std::isfinite(v)) fail(data_path, "sample " + std::to_string(n) + " is not finite");
        r.volume.values[n++] = static_cast<float>(v);
        p = q;
      }
      if (n < count) fail(data_path, "ascii data holds " + std::to_string(n) + " of " + std::to_string(count) + " samples (truncated)");
    } else {
      std::vector<std::uint8_t> bytes;
      bytes.reserve(raw_bytes);
      int nib = -1;
      for (char c : text) {
        if (std::isspace(static_cast<unsigned char>(c))) continue;
        int v;
        if (c >= '0' && c <= '9') v = c - '0';
        else if (c >= 'a' && c <= 'f') v = c - 'a' + 10;
        else if (c >= 'A' && c <= 'F') v = c - 'A' + 10;
        else fail(data_path, "hex data holds a non-hex character");
        if (nib < 0) nib = v;
        else {
          if (bytes.size() >= raw_bytes) fail(data_path, "hex data is over-long");
          bytes.push_back(static_cast<std::uint8_t>(nib * 16 + v));
          nib = -1;
        }
      }
      if (bytes.size() < raw_bytes) fail(data_path, "hex data is truncated");
      decode_samples(bytes.data(), count, type, big_endian, r.volume.values.data(), data_path);
    }
  }
  return r;
}

}  // namespace ctmesh::io::detail
