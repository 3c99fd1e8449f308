#include "meshio/read_mesh.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <string_view>
#include <unordered_map>

#include "core/errors.h"
#include "core/memory.h"

namespace ctmesh::meshio {
namespace {

namespace fs = std::filesystem;

[[noreturn]] void fail(const fs::path& path, const std::string& reason) {
  throw InvalidInput(path.string() + ": " + reason);
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::string read_all(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) fail(path, "no such file");
  if (fs::is_directory(path, ec)) fail(path, "is a directory, not a mesh file");
  const auto size = fs::file_size(path, ec);
  if (ec) fail(path, "cannot determine the file size: " + ec.message());
  if (size == 0) fail(path, "empty file");
  check_allocation(static_cast<std::size_t>(size), path.string() + ": reading the mesh file");
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open for reading");
  std::string data(static_cast<std::size_t>(size), '\0');
  in.read(data.data(), static_cast<std::streamsize>(size));
  if (static_cast<std::uintmax_t>(in.gcount()) != size) fail(path, "could not read the whole file");
  return data;
}

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f'; }

/// Whitespace tokenizer over a byte buffer that tracks line numbers for messages.
struct Cursor {
  const char* p;
  const char* end;
  std::size_t line = 1;

  bool at_end() {
    skip_ws();
    return p >= end;
  }
  void skip_ws() {
    while (p < end && is_space(*p)) {
      if (*p == '\n') ++line;
      ++p;
    }
  }
  /// Next whitespace-separated token; empty at the end of the buffer.
  std::string_view token() {
    skip_ws();
    const char* s = p;
    while (p < end && !is_space(*p)) ++p;
    return {s, static_cast<std::size_t>(p - s)};
  }
  void skip_line() {
    while (p < end && *p != '\n') ++p;
  }
};

template <class T>
bool parse_number(std::string_view tok, T& value) {
  if (!tok.empty() && tok.front() == '+') tok.remove_prefix(1);
  if (tok.empty()) return false;
  const auto res = std::from_chars(tok.data(), tok.data() + tok.size(), value);
  return res.ec == std::errc() && res.ptr == tok.data() + tok.size();
}

std::string show_token(std::string_view tok) {
  std::string s(tok.substr(0, 40));
  for (char& c : s)
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
  return "'" + s + (tok.size() > 40 ? "...'" : "'");
}

void reserve_checked(TriangleMesh& mesh, std::size_t nv, std::size_t nt, const fs::path& path) {
  check_allocation(saturating_mul(nv, sizeof(Eigen::Vector3d)), path.string() + ": vertex array");
  check_allocation(saturating_mul(nt, sizeof(std::array<int, 3>)), path.string() + ": triangle array");
  mesh.vertices.reserve(nv);
  mesh.triangles.reserve(nt);
}

void require_triangles(const TriangleMesh& mesh, const fs::path& path) {
  if (mesh.triangles.empty()) fail(path, "contains no triangles");
}

// ---------------------------------------------------------------- STL

/// Welds STL corners by their exact float32 coordinates (−0 folded onto +0).
class StlWelder {
 public:
  StlWelder(TriangleMesh& mesh, const fs::path& path) : mesh_(mesh), path_(path) {}
  int add(const std::array<float, 3>& p, std::size_t facet) {
    Key key{};
    for (int d = 0; d < 3; ++d) {
      if (!std::isfinite(p[d])) fail(path_, "facet " + std::to_string(facet) + " has a non-finite coordinate");
      const float v = p[d] == 0.0f ? 0.0f : p[d];
      std::memcpy(&key[d], &v, 4);
    }
    auto [it, inserted] = index_.emplace(key, static_cast<int>(mesh_.vertices.size()));
    if (inserted) {
      if (mesh_.vertices.size() >= static_cast<std::size_t>(std::numeric_limits<int>::max()))
        fail(path_, "too many vertices");
      mesh_.vertices.emplace_back(p[0], p[1], p[2]);
    }
    return it->second;
  }

 private:
  using Key = std::array<std::uint32_t, 3>;
  struct KeyHash {
    std::size_t operator()(const Key& k) const {
      std::uint64_t h = 1469598103934665603ull;
      for (std::uint32_t v : k) h = (h ^ v) * 1099511628211ull;
      return static_cast<std::size_t>(h ^ (h >> 29));
    }
  };
  TriangleMesh& mesh_;
  const fs::path& path_;
  std::unordered_map<Key, int, KeyHash> index_;
};

bool looks_like_ascii_stl(const std::string& data) {
  std::size_t i = 0;
  while (i < data.size() && is_space(data[i])) ++i;
  if (data.compare(i, 5, "solid") != 0) return false;
  const std::size_t n = std::min<std::size_t>(data.size(), 1024);
  for (std::size_t k = 0; k < n; ++k) {
    const unsigned char c = static_cast<unsigned char>(data[k]);
    if (c == 0 || (c < 0x20 && !is_space(static_cast<char>(c)))) return false;
  }
  return true;
}

float le_float(const char* p) {
  float f;
  std::memcpy(&f, p, 4);
  return f;
}

TriangleMesh read_stl_binary(const std::string& data, const fs::path& path) {
  std::uint32_t n = 0;
  std::memcpy(&n, data.data() + 80, 4);
  TriangleMesh mesh;
  reserve_checked(mesh, n / 2 + 3, n, path);
  StlWelder weld(mesh, path);
  const char* p = data.data() + 84;
  for (std::uint32_t f = 0; f < n; ++f, p += 50) {
    std::array<int, 3> t{};
    for (int c = 0; c < 3; ++c) {
      const char* q = p + 12 + 12 * c;
      t[c] = weld.add({le_float(q), le_float(q + 4), le_float(q + 8)}, f);
    }
    mesh.triangles.push_back(t);
  }
  require_triangles(mesh, path);
  return mesh;
}

TriangleMesh read_stl_ascii(const std::string& data, const fs::path& path) {
  TriangleMesh mesh;
  StlWelder weld(mesh, path);
  Cursor cur{data.data(), data.data() + data.size()};
  auto expect = [&](std::string_view word) {
    const std::size_t line = (cur.skip_ws(), cur.line);
    const std::string_view tok = cur.token();
    if (tok.empty()) fail(path, "truncated ASCII STL: expected '" + std::string(word) + "' at line " + std::to_string(line));
    if (lower(std::string(tok)) != word)
      fail(path, "malformed ASCII STL: expected '" + std::string(word) + "' at line " + std::to_string(line) +
                     ", found " + show_token(tok));
  };
  auto number = [&]() {
    const std::size_t line = (cur.skip_ws(), cur.line);
    const std::string_view tok = cur.token();
    if (tok.empty()) fail(path, "truncated ASCII STL: expected a number at line " + std::to_string(line));
    float v = 0;
    if (!parse_number(tok, v)) fail(path, "malformed ASCII STL: " + show_token(tok) + " at line " + std::to_string(line) + " is not a number");
    return v;
  };
  std::size_t solids = 0;
  while (!cur.at_end()) {
    expect("solid");
    cur.skip_line();  // solid name
    ++solids;
    for (;;) {
      cur.skip_ws();
      const std::size_t line = cur.line;
      const std::string word = lower(std::string(cur.token()));
      if (word.empty()) fail(path, "truncated ASCII STL: no 'endsolid'");
      if (word == "endsolid") {
        cur.skip_line();
        break;
      }
      if (word != "facet")
        fail(path, "malformed ASCII STL: expected 'facet' or 'endsolid' at line " + std::to_string(line) + ", found " + show_token(word));
      expect("normal");
      for (int d = 0; d < 3; ++d) number();
      expect("outer");
      expect("loop");
      std::array<int, 3> t{};
      const std::size_t facet = mesh.triangles.size();
      for (int c = 0; c < 3; ++c) {
        expect("vertex");
        const float x = number(), y = number(), z = number();
        t[c] = weld.add({x, y, z}, facet);
      }
      expect("endloop");
      expect("endfacet");
      mesh.triangles.push_back(t);
    }
  }
  if (solids == 0) fail(path, "malformed ASCII STL: no 'solid'");
  require_triangles(mesh, path);
  return mesh;
}

TriangleMesh read_stl(const std::string& data, const fs::path& path) {
  bool binary_size = false;
  if (data.size() >= 84) {
    std::uint32_t n = 0;
    std::memcpy(&n, data.data() + 80, 4);
    binary_size = static_cast<std::uint64_t>(data.size()) == 84ull + 50ull * n;
  }
  const bool ascii = looks_like_ascii_stl(data);
  if (binary_size && !ascii) return read_stl_binary(data, path);
  if (ascii) {
    if (!binary_size) return read_stl_ascii(data, path);
    // Starts with "solid" and has the size of a binary STL: binary files often carry a "solid" header.
    try {
      return read_stl_ascii(data, path);
    } catch (const InvalidInput&) {
      return read_stl_binary(data, path);
    }
  }
  if (data.size() < 84) fail(path, "truncated STL: " + std::to_string(data.size()) + " bytes, shorter than a binary STL header and not ASCII STL");
  std::uint32_t n = 0;
  std::memcpy(&n, data.data() + 80, 4);
  fail(path, "not an STL file: not ASCII ('solid ...'), and the size " + std::to_string(data.size()) +
                 " bytes does not match a binary STL of " + std::to_string(n) + " triangles (" +
                 std::to_string(84ull + 50ull * n) + " bytes; truncated or corrupt)");
}

// ---------------------------------------------------------------- PLY

enum class PlyType { i8, u8, i16, u16, i32, u32, f32, f64 };

bool ply_type(const std::string& name, PlyType& t) {
  static const std::pair<const char*, PlyType> table[] = {
      {"char", PlyType::i8},   {"int8", PlyType::i8},     {"uchar", PlyType::u8},    {"uint8", PlyType::u8},
      {"short", PlyType::i16}, {"int16", PlyType::i16},   {"ushort", PlyType::u16},  {"uint16", PlyType::u16},
      {"int", PlyType::i32},   {"int32", PlyType::i32},   {"uint", PlyType::u32},    {"uint32", PlyType::u32},
      {"float", PlyType::f32}, {"float32", PlyType::f32}, {"double", PlyType::f64},  {"float64", PlyType::f64}};
  for (const auto& [n, v] : table)
    if (name == n) {
      t = v;
      return true;
    }
  return false;
}

std::size_t ply_size(PlyType t) {
  switch (t) {
    case PlyType::i8: case PlyType::u8: return 1;
    case PlyType::i16: case PlyType::u16: return 2;
    case PlyType::i32: case PlyType::u32: case PlyType::f32: return 4;
    case PlyType::f64: return 8;
  }
  return 1;
}

bool ply_integral(PlyType t) { return t != PlyType::f32 && t != PlyType::f64; }

struct PlyProperty {
  std::string name;
  bool is_list = false;
  PlyType count_type = PlyType::u8;
  PlyType type = PlyType::f32;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyFormat { ascii, binary_le, binary_be };

/// Reads PLY values one at a time, from text tokens or from binary bytes.
class PlyValues {
 public:
  PlyValues(const std::string& data, std::size_t start, PlyFormat format, const fs::path& path)
      : data_(data), pos_(start), format_(format), path_(path), cur_{data.data() + start, data.data() + data.size()} {}

  double read(PlyType t, const char* what) {
    if (format_ == PlyFormat::ascii) {
      const std::string_view tok = cur_.token();
      if (tok.empty()) fail(path_, std::string("truncated PLY: data ends while reading ") + what);
      double v = 0;
      if (!parse_number(tok, v)) fail(path_, std::string("malformed PLY: ") + show_token(tok) + " is not a number (" + what + ")");
      if (ply_integral(t) && v != std::floor(v))
        fail(path_, std::string("malformed PLY: ") + show_token(tok) + " is not an integer (" + what + ")");
      return v;
    }
    const std::size_t n = ply_size(t);
    if (data_.size() - pos_ < n) fail(path_, std::string("truncated PLY: binary data ends while reading ") + what);
    unsigned char b[8];
    std::memcpy(b, data_.data() + pos_, n);
    pos_ += n;
    if (format_ == PlyFormat::binary_be) std::reverse(b, b + n);
    switch (t) {
      case PlyType::i8: { std::int8_t v; std::memcpy(&v, b, 1); return v; }
      case PlyType::u8: return b[0];
      case PlyType::i16: { std::int16_t v; std::memcpy(&v, b, 2); return v; }
      case PlyType::u16: { std::uint16_t v; std::memcpy(&v, b, 2); return v; }
      case PlyType::i32: { std::int32_t v; std::memcpy(&v, b, 4); return v; }
      case PlyType::u32: { std::uint32_t v; std::memcpy(&v, b, 4); return v; }
      case PlyType::f32: { float v; std::memcpy(&v, b, 4); return v; }
      case PlyType::f64: { double v; std::memcpy(&v, b, 8); return v; }
    }
    return 0;
  }
  /// Bytes (binary) or characters (ascii) left; an upper bound of the values left.
  std::size_t remaining() const {
    return format_ == PlyFormat::ascii ? static_cast<std::size_t>(cur_.end - cur_.p) : data_.size() - pos_;
  }
  bool ascii_at_end() { return cur_.at_end(); }

 private:
  const std::string& data_;
  std::size_t pos_;
  PlyFormat format_;
  const fs::path& path_;
  Cursor cur_;
};

TriangleMesh read_ply(const std::string& data, const fs::path& path) {
  // Header: lines up to and including "end_header".
  std::size_t pos = 0;
  std::vector<PlyElement> elements;
  PlyFormat format = PlyFormat::ascii;
  bool have_format = false, first = true, ended = false;
  std::size_t line_no = 0;
  while (pos < data.size()) {
    std::size_t eol = data.find('\n', pos);
    if (eol == std::string::npos) eol = data.size();
    std::string line = data.substr(pos, eol - pos);
    pos = std::min(eol + 1, data.size());
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    Cursor c{line.data(), line.data() + line.size()};
    const std::string key(c.token());
    if (first) {
      if (key != "ply") fail(path, "not a PLY file (does not start with 'ply')");
      first = false;
      continue;
    }
    const std::string where = " (header line " + std::to_string(line_no) + ")";
    if (key.empty() || key == "comment" || key == "obj_info") continue;
    if (key == "format") {
      const std::string f(c.token()), v(c.token());
      if (f == "ascii") format = PlyFormat::ascii;
      else if (f == "binary_little_endian") format = PlyFormat::binary_le;
      else if (f == "binary_big_endian") format = PlyFormat::binary_be;
      else fail(path, "unknown PLY format " + show_token(f) + where);
      if (v != "1.0") fail(path, "unsupported PLY version " + show_token(v) + where);
      have_format = true;
    } else if (key == "element") {
      PlyElement e;
      e.name = std::string(c.token());
      const std::string_view count = c.token();
      if (e.name.empty() || !parse_number(count, e.count)) fail(path, "malformed PLY element line" + where);
      elements.push_back(std::move(e));
    } else if (key == "property") {
      if (elements.empty()) fail(path, "PLY property before any element" + where);
      PlyProperty prop;
      std::string type(c.token());
      if (type == "list") {
        prop.is_list = true;
        if (!ply_type(std::string(c.token()), prop.count_type) || !ply_integral(prop.count_type))
          fail(path, "malformed PLY list property (count type)" + where);
        type = std::string(c.token());
      }
      if (!ply_type(type, prop.type)) fail(path, "unknown PLY property type " + show_token(type) + where);
      prop.name = std::string(c.token());
      if (prop.name.empty()) fail(path, "PLY property without a name" + where);
      elements.back().properties.push_back(prop);
    } else if (key == "end_header") {
      ended = true;
      break;
    } else {
      fail(path, "unknown PLY header keyword " + show_token(key) + where);
    }
  }
  if (!ended) fail(path, "truncated PLY header (no end_header)");
  if (!have_format) fail(path, "PLY header has no format line");

  PlyValues values(data, pos, format, path);
  TriangleMesh mesh;
  bool have_vertices = false, have_faces = false;
  for (const PlyElement& e : elements) {
    // Every instance takes at least one byte (binary) or two characters (text) per scalar.
    std::size_t min_bytes = 0;
    for (const auto& p : e.properties) min_bytes += p.is_list ? ply_size(p.count_type) : ply_size(p.type);
    if (format == PlyFormat::ascii) min_bytes = 2 * e.properties.size();
    if (min_bytes > 0 && e.count > values.remaining() / min_bytes)
      fail(path, "PLY element '" + e.name + "' count " + std::to_string(e.count) +
                     " does not fit in the file (truncated, or counts do not match)");
    if (e.properties.empty() && e.count > 0) fail(path, "PLY element '" + e.name + "' has no properties");
    const std::string what = e.name + " element";
    if (e.name == "vertex") {
      if (have_vertices) fail(path, "PLY header has two vertex elements");
      have_vertices = true;
      int ix = -1, iy = -1, iz = -1;
      for (std::size_t k = 0; k < e.properties.size(); ++k) {
        const auto& p = e.properties[k];
        int* slot = p.name == "x" ? &ix : p.name == "y" ? &iy : p.name == "z" ? &iz : nullptr;
        if (slot) {
          if (p.is_list) fail(path, "PLY vertex property '" + p.name + "' is a list");
          *slot = static_cast<int>(k);
        }
      }
      if (ix < 0 || iy < 0 || iz < 0) fail(path, "PLY vertex element lacks x, y or z");
      if (e.count > static_cast<std::uint64_t>(std::numeric_limits<int>::max())) fail(path, "too many PLY vertices");
      reserve_checked(mesh, static_cast<std::size_t>(e.count), 0, path);
      for (std::uint64_t v = 0; v < e.count; ++v) {
        Eigen::Vector3d xyz;
        for (std::size_t k = 0; k < e.properties.size(); ++k) {
          const auto& p = e.properties[k];
          if (p.is_list) {
            const double n = values.read(p.count_type, "a vertex list count");
            if (n < 0) fail(path, "negative PLY list count");
            for (double m = 0; m < n; ++m) values.read(p.type, "a vertex list value");
            continue;
          }
          const double x = values.read(p.type, "vertex data");
          const int kk = static_cast<int>(k);
          if (kk == ix || kk == iy || kk == iz) {
            if (!std::isfinite(x)) fail(path, "vertex " + std::to_string(v) + " has a non-finite coordinate");
            xyz[kk == ix ? 0 : kk == iy ? 1 : 2] = x;
          }
        }
        mesh.vertices.push_back(xyz);
      }
    } else if (e.name == "face") {
      if (have_faces) fail(path, "PLY header has two face elements");
      have_faces = true;
      int il = -1;
      for (std::size_t k = 0; k < e.properties.size(); ++k) {
        const auto& p = e.properties[k];
        if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) il = static_cast<int>(k);
      }
      if (il < 0) fail(path, "PLY face element has no 'vertex_indices' list");
      if (!ply_integral(e.properties[static_cast<std::size_t>(il)].type)) fail(path, "PLY vertex_indices are not integers");
      check_allocation(saturating_mul(static_cast<std::size_t>(std::min<std::uint64_t>(e.count, SIZE_MAX / 64)),
                                      sizeof(std::array<int, 3>)),
                       path.string() + ": triangle array");
      mesh.triangles.reserve(static_cast<std::size_t>(e.count));
      std::vector<int> poly;
      for (std::uint64_t f = 0; f < e.count; ++f) {
        for (std::size_t k = 0; k < e.properties.size(); ++k) {
          const auto& p = e.properties[k];
          if (!p.is_list) {
            values.read(p.type, "face data");
            continue;
          }
          const double n = values.read(p.count_type, "a face list count");
          if (!(n >= 0 && n <= 1e6)) fail(path, "face " + std::to_string(f) + " has an invalid list count");
          if (static_cast<int>(k) != il) {
            for (double m = 0; m < n; ++m) values.read(p.type, "a face list value");
            continue;
          }
          if (n < 3) fail(path, "face " + std::to_string(f) + " has " + std::to_string(static_cast<int>(n)) + " vertices (fewer than 3)");
          poly.clear();
          for (double m = 0; m < n; ++m) {
            const double idx = values.read(p.type, "a vertex index");
            // Written as a double: an ASCII index such as "inf" or "1e300" must not reach an
            // integer conversion (undefined behaviour).
            if (!have_vertices || !(idx >= 0 && idx < static_cast<double>(mesh.vertices.size()))) {
              std::ostringstream s;
              s << "face " << f << " has vertex index " << idx << " out of range [0, " << mesh.vertices.size() << ")";
              fail(path, s.str());
            }
            poly.push_back(static_cast<int>(idx));
          }
          for (std::size_t m = 1; m + 1 < poly.size(); ++m) mesh.triangles.push_back({poly[0], poly[m], poly[m + 1]});
        }
      }
    } else {
      for (std::uint64_t i = 0; i < e.count; ++i)
        for (const auto& p : e.properties) {
          if (!p.is_list) {
            values.read(p.type, what.c_str());
            continue;
          }
          const double n = values.read(p.count_type, what.c_str());
          if (n < 0) fail(path, "negative PLY list count");
          if (n > static_cast<double>(values.remaining())) fail(path, "truncated PLY: list longer than the rest of the file");
          for (double m = 0; m < n; ++m) values.read(p.type, what.c_str());
        }
    }
  }
  if (format == PlyFormat::ascii && !values.ascii_at_end())
    fail(path, "PLY has more data than its header announces (counts do not match)");
  if (!have_vertices) fail(path, "PLY has no vertex element");
  require_triangles(mesh, path);
  return mesh;
}

// ---------------------------------------------------------------- OBJ / OFF helpers

/// Splits `data` into lines with comments ('#' to the end of the line) removed.
struct LineReader {
  const std::string& data;
  std::size_t pos = 0;
  std::size_t line_no = 0;
  /// Next line (comment stripped, may be blank); false at the end.
  bool next(std::string_view& line) {
    if (pos >= data.size()) return false;
    std::size_t eol = data.find('\n', pos);
    if (eol == std::string::npos) eol = data.size();
    line = std::string_view(data).substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    const std::size_t hash = line.find('#');
    if (hash != std::string_view::npos) line = line.substr(0, hash);
    return true;
  }
  /// Next line that is not blank after stripping comments.
  bool next_nonblank(std::string_view& line) {
    while (next(line)) {
      Cursor c{line.data(), line.data() + line.size()};
      if (!c.at_end()) return true;
    }
    return false;
  }
};

// ---------------------------------------------------------------- OBJ

TriangleMesh read_obj(const std::string& data, const fs::path& path) {
  TriangleMesh mesh;
  LineReader lines{data};
  std::string_view line;
  long long n_vt = 0, n_vn = 0;
  std::vector<int> poly;
  // Positive references may point forward in some exporters' files; they are checked at the end.
  std::size_t max_positive = 0, max_positive_line = 0;
  while (lines.next(line)) {
    Cursor c{line.data(), line.data() + line.size()};
    const std::string_view key = c.token();
    const std::string where = " at line " + std::to_string(lines.line_no);
    if (key == "v") {
      Eigen::Vector3d p;
      for (int d = 0; d < 3; ++d) {
        const std::string_view tok = c.token();
        if (tok.empty()) fail(path, "vertex with fewer than 3 coordinates" + where);
        if (!parse_number(tok, p[d])) fail(path, show_token(tok) + " is not a number" + where);
        if (!std::isfinite(p[d])) fail(path, "non-finite vertex coordinate" + where);
      }
      if (mesh.vertices.size() >= static_cast<std::size_t>(std::numeric_limits<int>::max())) fail(path, "too many vertices");
      mesh.vertices.push_back(p);
    } else if (key == "vt") {
      ++n_vt;
    } else if (key == "vn") {
      ++n_vn;
    } else if (key == "f") {
      poly.clear();
      for (std::string_view tok = c.token(); !tok.empty(); tok = c.token()) {
        std::array<std::string_view, 3> part{};
        int np = 0;
        std::size_t s = 0;
        for (;;) {
          const std::size_t slash = tok.find('/', s);
          if (np >= 3) fail(path, "malformed face reference " + show_token(tok) + where);
          part[static_cast<std::size_t>(np++)] = tok.substr(s, slash == std::string_view::npos ? std::string_view::npos : slash - s);
          if (slash == std::string_view::npos) break;
          s = slash + 1;
        }
        long long idx = 0;
        if (!parse_number(part[0], idx) || idx == 0) fail(path, "malformed face reference " + show_token(tok) + where);
        const long long counts[3] = {static_cast<long long>(mesh.vertices.size()), n_vt, n_vn};
        for (int k = 1; k < np; ++k) {
          if (part[static_cast<std::size_t>(k)].empty()) continue;
          long long r = 0;
          if (!parse_number(part[static_cast<std::size_t>(k)], r) || r == 0) fail(path, "malformed face reference " + show_token(tok) + where);
          const long long resolved = r < 0 ? counts[k] + r : r - 1;
          if (resolved < 0 || (r < 0 && resolved >= counts[k]))
            fail(path, std::string(k == 1 ? "texture" : "normal") + " index " + std::to_string(r) + " out of range" + where);
        }
        long long resolved = 0;
        if (idx < 0) {
          resolved = static_cast<long long>(mesh.vertices.size()) + idx;
          if (resolved < 0) fail(path, "vertex index " + std::to_string(idx) + " out of range (only " + std::to_string(mesh.vertices.size()) + " vertices defined)" + where);
        } else {
          resolved = idx - 1;
          if (resolved > std::numeric_limits<int>::max()) fail(path, "vertex index " + std::to_string(idx) + " out of range" + where);
          if (static_cast<std::size_t>(resolved) >= max_positive) {
            max_positive = static_cast<std::size_t>(resolved) + 1;
            max_positive_line = lines.line_no;
          }
        }
        poly.push_back(static_cast<int>(resolved));
      }
      if (poly.size() < 3) fail(path, "face with " + std::to_string(poly.size()) + " vertices (fewer than 3)" + where);
      for (std::size_t m = 1; m + 1 < poly.size(); ++m) mesh.triangles.push_back({poly[0], poly[m], poly[m + 1]});
    }
    // Other statements (vp, g, o, s, usemtl, mtllib, l, p, curves, ...) do not affect the triangles.
  }
  if (max_positive > mesh.vertices.size())
    fail(path, "vertex index " + std::to_string(max_positive) + " out of range (" + std::to_string(mesh.vertices.size()) +
                   " vertices) at line " + std::to_string(max_positive_line));
  require_triangles(mesh, path);
  return mesh;
}

// ---------------------------------------------------------------- OFF

TriangleMesh read_off(const std::string& data, const fs::path& path) {
  LineReader lines{data};
  std::string_view line;
  if (!lines.next_nonblank(line)) fail(path, "empty OFF file");
  Cursor c{line.data(), line.data() + line.size()};
  std::string key(c.token());
  // Optional prefixes: ST (texture), C (colour), N (normal); 4 and n (other dimensions) are refused.
  std::string k = key;
  if (k.rfind("ST", 0) == 0) k = k.substr(2);
  if (!k.empty() && k[0] == 'C') k = k.substr(1);
  if (!k.empty() && k[0] == 'N') k = k.substr(1);
  if (k != "OFF") {
    if (key.find("OFF") != std::string::npos) fail(path, "unsupported OFF variant " + show_token(key) + " (only 3-D OFF)");
    fail(path, "not an OFF file (does not start with 'OFF')");
  }
  std::string_view tok = c.token();
  if (tok == "BINARY") fail(path, "binary OFF is not supported");
  if (tok.empty()) {
    if (!lines.next_nonblank(line)) fail(path, "truncated OFF: no vertex/face counts");
    c = Cursor{line.data(), line.data() + line.size()};
    tok = c.token();
  }
  long long nv = -1, nf = -1;
  if (!parse_number(tok, nv) || !parse_number(c.token(), nf) || nv < 0 || nf < 0)
    fail(path, "malformed OFF counts at line " + std::to_string(lines.line_no));
  // Each vertex line takes at least 6 characters, each face line at least 8.
  if (static_cast<unsigned long long>(nv) > data.size() / 6 || static_cast<unsigned long long>(nf) > data.size() / 8)
    fail(path, "OFF counts " + std::to_string(nv) + " vertices, " + std::to_string(nf) + " faces do not fit the file size (truncated or wrong counts)");
  TriangleMesh mesh;
  reserve_checked(mesh, static_cast<std::size_t>(nv), static_cast<std::size_t>(nf), path);
  for (long long v = 0; v < nv; ++v) {
    if (!lines.next_nonblank(line))
      fail(path, "truncated OFF: " + std::to_string(v) + " of " + std::to_string(nv) + " vertices");
    Cursor lc{line.data(), line.data() + line.size()};
    Eigen::Vector3d p;
    for (int d = 0; d < 3; ++d) {
      const std::string_view t = lc.token();
      if (!parse_number(t, p[d])) fail(path, "malformed OFF vertex at line " + std::to_string(lines.line_no));
      if (!std::isfinite(p[d])) fail(path, "non-finite OFF vertex coordinate at line " + std::to_string(lines.line_no));
    }
    mesh.vertices.push_back(p);
  }
  std::vector<int> poly;
  for (long long f = 0; f < nf; ++f) {
    if (!lines.next_nonblank(line)) fail(path, "truncated OFF: " + std::to_string(f) + " of " + std::to_string(nf) + " faces");
    Cursor lc{line.data(), line.data() + line.size()};
    const std::string where = " at line " + std::to_string(lines.line_no);
    long long n = 0;
    if (!parse_number(lc.token(), n)) fail(path, "malformed OFF face" + where);
    if (n < 3) fail(path, "OFF face with " + std::to_string(n) + " vertices (fewer than 3)" + where);
    poly.clear();
    for (long long m = 0; m < n; ++m) {
      const std::string_view t = lc.token();
      long long idx = 0;
      if (t.empty()) fail(path, "OFF face has fewer indices than its count" + where);
      if (!parse_number(t, idx)) fail(path, "malformed OFF face index " + show_token(t) + where);
      if (idx < 0 || idx >= nv) fail(path, "OFF vertex index " + std::to_string(idx) + " out of range [0, " + std::to_string(nv) + ")" + where);
      poly.push_back(static_cast<int>(idx));
    }
    for (std::size_t m = 1; m + 1 < poly.size(); ++m) mesh.triangles.push_back({poly[0], poly[m], poly[m + 1]});
  }
  if (lines.next_nonblank(line))
    fail(path, "OFF has more lines than its counts announce (line " + std::to_string(lines.line_no) + ")");
  require_triangles(mesh, path);
  return mesh;
}

}  // namespace

TriangleMesh read_mesh(const std::filesystem::path& path) {
  const std::string ext = lower(path.extension().string());
  if (ext != ".stl" && ext != ".ply" && ext != ".obj" && ext != ".off")
    fail(path, "unknown mesh format '" + (ext.empty() ? std::string("(no extension)") : ext) +
                   "' (readable: .stl, .ply, .obj, .off)");
  const std::string data = read_all(path);
  if (ext == ".stl") return read_stl(data, path);
  if (ext == ".ply") return read_ply(data, path);
  if (ext == ".obj") return read_obj(data, path);
  return read_off(data, path);
}

std::vector<std::string> readable_mesh_extensions() { return {".stl", ".ply", ".obj", ".off"}; }

}  // namespace ctmesh::meshio
