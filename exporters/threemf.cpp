#include "exporters/threemf.h"

#include "core/xml.h"

#include <zip.h>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <ctime>
#include <fstream>
#include <numeric>
#include <utility>

#include "core/atomic_file.h"
#include "core/errors.h"

namespace ctmesh::exporters {
namespace {

constexpr const char* kContentTypes =
    "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
    "<Types xmlns=\"http://schemas.openxmlformats.org/package/2006/content-types\">\n"
    " <Default Extension=\"rels\" ContentType=\"application/vnd.openxmlformats-package.relationships+xml\"/>\n"
    " <Default Extension=\"model\" ContentType=\"application/vnd.ms-package.3dmanufacturing-3dmodel+xml\"/>\n"
    "</Types>\n";

constexpr const char* kRels =
    "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
    "<Relationships xmlns=\"http://schemas.openxmlformats.org/package/2006/relationships\">\n"
    " <Relationship Target=\"/3D/3dmodel.model\" Id=\"rel0\" "
    "Type=\"http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel\"/>\n"
    "</Relationships>\n";

/// Namespace of our own metadata names (the core spec requires a prefix for names it
/// does not define). It is an identifier, not a URL that must resolve.
constexpr const char* kCtmeshNamespace = "http://ctmesh.org/3mf/metadata/2026";

bool is_digits(const std::string& s, std::size_t pos, std::size_t n) {
  if (pos + n > s.size()) return false;
  for (std::size_t i = pos; i < pos + n; ++i)
    if (s[i] < '0' || s[i] > '9') return false;
  return true;
}

/// Parses "YYYY-MM-DD" or "YYYY-MM-DDThh:mm:ssZ"; returns false when malformed.
bool parse_date(const std::string& s, std::tm* out) {
  std::tm t{};
  const bool date_ok = s.size() >= 10 && is_digits(s, 0, 4) && s[4] == '-' && is_digits(s, 5, 2) &&
                       s[7] == '-' && is_digits(s, 8, 2);
  if (!date_ok) return false;
  t.tm_year = std::stoi(s.substr(0, 4)) - 1900;
  t.tm_mon = std::stoi(s.substr(5, 2)) - 1;
  t.tm_mday = std::stoi(s.substr(8, 2));
  if (s.size() == 10) {
  } else if (s.size() == 20 && s[10] == 'T' && is_digits(s, 11, 2) && s[13] == ':' && is_digits(s, 14, 2) &&
             s[16] == ':' && is_digits(s, 17, 2) && s[19] == 'Z') {
    t.tm_hour = std::stoi(s.substr(11, 2));
    t.tm_min = std::stoi(s.substr(14, 2));
    t.tm_sec = std::stoi(s.substr(17, 2));
  } else {
    return false;
  }
  if (t.tm_year < 80 || t.tm_mon < 0 || t.tm_mon > 11 || t.tm_mday < 1 || t.tm_mday > 31 || t.tm_hour > 23 ||
      t.tm_min > 59 || t.tm_sec > 60)
    return false;  // 1980 is the earliest time a zip entry can carry
  if (out) *out = t;
  return true;
}

std::string now_utc() {
  const std::time_t now = std::time(nullptr);
  std::tm t{};
  gmtime_r(&now, &t);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &t);
  return buf;
}

/// Shortest decimal text that reads back to exactly the float32 value (std::to_chars is
/// locale independent, so no decimal comma can appear).
void append_float(std::string& out, float value) {
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof buf, value);
  out.append(buf, res.ptr);
}

void append_int(std::string& out, long long value) {
  char buf[24];
  const auto res = std::to_chars(buf, buf + sizeof buf, value);
  out.append(buf, res.ptr);
}

int find_root(std::vector<int>& parent, int x) {
  while (parent[x] != x) {
    parent[x] = parent[parent[x]];
    x = parent[x];
  }
  return x;
}

/// Triangle index lists of the objects: connected components over shared (undirected) edges,
/// restricted to triangles of the same region, ordered by their first triangle.
/// (A private union-find; check::face_components did not exist when this was written and the
/// region restriction is specific to the writer.)
std::vector<std::vector<int>> split_objects(const TriangleMesh& mesh, const std::vector<int>& keep,
                                            const std::vector<int>& regions) {
  const int nf = static_cast<int>(mesh.triangles.size());
  std::vector<int> parent(nf);
  std::iota(parent.begin(), parent.end(), 0);
  struct EdgeRef {
    std::uint64_t key;
    int tri;
  };
  std::vector<EdgeRef> edges;
  edges.reserve(keep.size() * 3);
  for (int f : keep) {
    const auto& t = mesh.triangles[f];
    for (int c = 0; c < 3; ++c) {
      const auto a = static_cast<std::uint32_t>(t[c]);
      const auto b = static_cast<std::uint32_t>(t[(c + 1) % 3]);
      const std::uint64_t key = (static_cast<std::uint64_t>(std::min(a, b)) << 32) | std::max(a, b);
      edges.push_back({key, f});
    }
  }
  std::sort(edges.begin(), edges.end(),
            [](const EdgeRef& x, const EdgeRef& y) { return x.key < y.key || (x.key == y.key && x.tri < y.tri); });
  for (std::size_t i = 1; i < edges.size(); ++i) {
    if (edges[i].key != edges[i - 1].key) continue;
    const int f = edges[i].tri, g = edges[i - 1].tri;
    if (!regions.empty() && regions[f] != regions[g]) continue;
    const int rf = find_root(parent, f), rg = find_root(parent, g);
    if (rf != rg) parent[std::max(rf, rg)] = std::min(rf, rg);
  }
  std::vector<int> object_of_root(nf, -1);
  std::vector<std::vector<int>> objects;
  for (int f : keep) {
    const int r = find_root(parent, f);
    if (object_of_root[r] < 0) {
      object_of_root[r] = static_cast<int>(objects.size());
      objects.emplace_back();
    }
    objects[object_of_root[r]].push_back(f);
  }
  return objects;
}

using Float3 = std::array<float, 3>;

Eigen::Vector3d as_vec(const Float3& p) { return Eigen::Vector3d(p[0], p[1], p[2]); }

/// Generalised winding number of the closed triangle set `tris` around `q`: the sum of the
/// solid angles of the triangles (Van Oosterom & Strackee 1983) over 4 pi; about 1 inside an
/// outward-oriented closed shell, 0 outside.
double winding_number(const TriangleMesh& mesh, const std::vector<Float3>& pos, const std::vector<int>& tris,
                      const Eigen::Vector3d& q) {
  double sum = 0.0;
  for (int f : tris) {
    const auto& t = mesh.triangles[f];
    const Eigen::Vector3d a = as_vec(pos[t[0]]) - q, b = as_vec(pos[t[1]]) - q, c = as_vec(pos[t[2]]) - q;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double num = a.dot(b.cross(c));
    const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    sum += 2.0 * std::atan2(num, den);
  }
  return sum / (4.0 * 3.14159265358979323846);
}

/// Joins every inward-oriented shell (negative volume: a cavity) to the object of the smallest
/// outward shell of the same region that encloses it, so that a cavity stays a hole in its
/// bone instead of becoming a separate part (a slicer would turn an inside-out part into a
/// solid). Shells enclosed by nothing stay objects of their own.
std::vector<std::vector<int>> attach_cavities(const TriangleMesh& mesh, const std::vector<Float3>& pos,
                                              std::vector<std::vector<int>> shells, const std::vector<int>& regions) {
  const std::size_t n = shells.size();
  std::vector<double> volume(n, 0.0);
  std::vector<Eigen::AlignedBox3d> bbox(n);
  for (std::size_t s = 0; s < n; ++s)
    for (int f : shells[s]) {
      const auto& t = mesh.triangles[f];
      const Eigen::Vector3d a = as_vec(pos[t[0]]), b = as_vec(pos[t[1]]), c = as_vec(pos[t[2]]);
      volume[s] += a.dot(b.cross(c)) / 6.0;
      bbox[s].extend(a);
      bbox[s].extend(b);
      bbox[s].extend(c);
    }
  std::vector<std::size_t> outer_by_volume;
  for (std::size_t s = 0; s < n; ++s)
    if (volume[s] > 0.0) outer_by_volume.push_back(s);
  std::sort(outer_by_volume.begin(), outer_by_volume.end(),
            [&](std::size_t x, std::size_t y) { return volume[x] < volume[y]; });
  std::vector<long> host(n, -1);
  for (std::size_t s = 0; s < n; ++s) {
    if (volume[s] >= 0.0) continue;
    // The centroid of one of its triangles: on the cavity, off every other shell (shells that
    // touched along an edge would be one component).
    const auto& t = mesh.triangles[shells[s].front()];
    const Eigen::Vector3d q = (as_vec(pos[t[0]]) + as_vec(pos[t[1]]) + as_vec(pos[t[2]])) / 3.0;
    const int region = regions.empty() ? 0 : regions[shells[s].front()];
    for (std::size_t o : outer_by_volume) {
      if (volume[o] < -volume[s] || !bbox[o].contains(bbox[s])) continue;
      if (!regions.empty() && regions[shells[o].front()] != region) continue;
      if (winding_number(mesh, pos, shells[o], q) > 0.5) {
        host[s] = static_cast<long>(o);
        break;
      }
    }
  }
  std::vector<std::vector<int>> objects;
  std::vector<long> object_of(n, -1);
  for (std::size_t s = 0; s < n; ++s) {
    if (host[s] >= 0) continue;
    object_of[s] = static_cast<long>(objects.size());
    objects.push_back(std::move(shells[s]));
  }
  for (std::size_t s = 0; s < n; ++s)
    if (host[s] >= 0) {
      auto& o = objects[object_of[host[s]]];
      o.insert(o.end(), shells[s].begin(), shells[s].end());
    }
  return objects;
}

/// RAII owner of a zip archive built in memory (a libzip buffer source), so that libzip never
/// writes a file of its own: zip_close() on a path would write `<path>.XXXXXX` next to it,
/// which an interrupted run would leave behind (the signal handler only knows our temporary
/// file). bytes() returns the finished archive; the caller writes it atomically.
class ZipWriter {
 public:
  explicit ZipWriter(const std::filesystem::path& target) : target_(target) {
    zip_error_t ze;
    zip_error_init(&ze);
    source_ = zip_source_buffer_create(nullptr, 0, 0, &ze);
    if (source_) zip_ = zip_open_from_source(source_, ZIP_TRUNCATE, &ze);
    if (!zip_) {
      const std::string msg = zip_error_strerror(&ze);
      zip_error_fini(&ze);
      if (source_) zip_source_free(source_);
      throw IoError(target_.string() + ": cannot create the 3MF package (" + msg + ")");
    }
    zip_error_fini(&ze);
    zip_source_keep(source_);  // the archive's bytes outlive zip_close()
  }
  ZipWriter(const ZipWriter&) = delete;
  ZipWriter& operator=(const ZipWriter&) = delete;
  ~ZipWriter() {
    if (zip_) zip_discard(zip_);
    if (source_) zip_source_free(source_);
  }

  /// Adds an entry; `data` must stay alive until close().
  void add(const char* name, const std::string& data, int level, std::time_t mtime) {
    zip_source_t* src = zip_source_buffer(zip_, data.data(), data.size(), 0);
    if (!src) fail("zip_source_buffer");
    const zip_int64_t index = zip_file_add(zip_, name, src, ZIP_FL_OVERWRITE | ZIP_FL_ENC_UTF_8);
    if (index < 0) {
      zip_source_free(src);
      fail("zip_file_add");
    }
    const auto idx = static_cast<zip_uint64_t>(index);
    if (zip_set_file_compression(zip_, idx, ZIP_CM_DEFLATE, static_cast<zip_uint32_t>(level)) < 0)
      fail("zip_set_file_compression");
    if (zip_file_set_mtime(zip_, idx, mtime, 0) < 0) fail("zip_file_set_mtime");
  }

  /// Finishes the archive and returns its bytes.
  std::string close() {
    if (zip_close(zip_) < 0) {
      const std::string msg = zip_strerror(zip_);
      throw IoError(target_.string() + ": cannot write the 3MF package (" + msg + ")");
    }
    zip_ = nullptr;
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_source_stat(source_, &st) < 0 || !(st.valid & ZIP_STAT_SIZE) || zip_source_open(source_) < 0)
      throw IoError(target_.string() + ": cannot read back the 3MF package from memory");
    std::string bytes(static_cast<std::size_t>(st.size), '\0');
    const zip_int64_t got = bytes.empty() ? 0 : zip_source_read(source_, &bytes[0], st.size);
    zip_source_close(source_);
    if (got < 0 || static_cast<zip_uint64_t>(got) != st.size)
      throw IoError(target_.string() + ": cannot read back the 3MF package from memory");
    return bytes;
  }

 private:
  [[noreturn]] void fail(const char* what) {
    throw ExternalToolError(target_.string() + ": libzip " + what + " failed (" + zip_strerror(zip_) + ")");
  }
  std::filesystem::path target_;
  zip_source_t* source_ = nullptr;
  zip_t* zip_ = nullptr;
};

}  // namespace

void ThreeMfParams::validate() const {
  if (!creation_date.empty() && !parse_date(creation_date, nullptr))
    throw InvalidParameter("ThreeMfParams.creation_date: '" + creation_date +
                           "' is not YYYY-MM-DD or YYYY-MM-DDThh:mm:ssZ (year >= 1980)");
  for (std::size_t i = 0; i < triangle_regions.size(); ++i)
    if (triangle_regions[i] < 0)
      throw InvalidParameter("ThreeMfParams.triangle_regions[" + std::to_string(i) + "] = " +
                             std::to_string(triangle_regions[i]) + " is negative");
  if (deflate_level < 1 || deflate_level > 9)
    throw InvalidParameter("ThreeMfParams.deflate_level = " + std::to_string(deflate_level) +
                           " is outside [1, 9]");
}

ThreeMfReport write_3mf(const TriangleMesh& mesh, const std::filesystem::path& path, const ThreeMfParams& params) {
  params.validate();
  const std::string what = "write_3mf(" + path.string() + ")";
  if (mesh.triangles.empty()) throw InvalidInput(what + ": the mesh has no triangles");
  if (!params.triangle_regions.empty() && params.triangle_regions.size() != mesh.triangles.size())
    throw InvalidInput(what + ": triangle_regions has " + std::to_string(params.triangle_regions.size()) +
                       " labels for " + std::to_string(mesh.triangles.size()) + " triangles");
  const long long nv = static_cast<long long>(mesh.vertices.size());
  if (nv > 0x7fffffffLL) throw InvalidInput(what + ": too many vertices (" + std::to_string(nv) + ")");

  // float32 positions, as a 3MF consumer will store them; checked for range here so that
  // no file is written that a reader would refuse.
  std::vector<std::array<float, 3>> pos(mesh.vertices.size());
  for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
    for (int c = 0; c < 3; ++c) pos[v][c] = static_cast<float>(mesh.vertices[v][c]);
    if (!std::isfinite(pos[v][0]) || !std::isfinite(pos[v][1]) || !std::isfinite(pos[v][2]))
      throw InvalidInput(what + ": vertex " + std::to_string(v) + " has a non-finite coordinate");
  }
  ThreeMfReport report;
  std::vector<int> keep;
  keep.reserve(mesh.triangles.size());
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    for (int c = 0; c < 3; ++c)
      if (t[c] < 0 || t[c] >= nv)
        throw InvalidInput(what + ": triangle " + std::to_string(f) + " has vertex index " + std::to_string(t[c]) +
                           " out of range [0, " + std::to_string(nv) + ")");
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2])
      ++report.degenerate_dropped;
    else
      keep.push_back(static_cast<int>(f));
  }
  if (keep.empty()) throw InvalidInput(what + ": every triangle repeats a vertex index");

  const auto shells = split_objects(mesh, keep, params.triangle_regions);
  report.shells = shells.size();
  const auto objects = attach_cavities(mesh, pos, shells, params.triangle_regions);
  report.objects = objects.size();
  report.creation_date = params.creation_date.empty() ? now_utc() : params.creation_date;
  std::tm tm_date{};
  parse_date(report.creation_date, &tm_date);
  const std::time_t mtime = timegm(&tm_date);
  const std::string title = params.title.empty() ? path.stem().string() : params.title;

  // Object names: per region when names are given, otherwise "<title> component k".
  std::vector<std::string> names(objects.size());
  {
    std::vector<int> per_region_total, per_region_seen;
    auto region_of = [&](std::size_t o) {
      return params.triangle_regions.empty() ? 0 : params.triangle_regions[objects[o].front()];
    };
    for (std::size_t o = 0; o < objects.size(); ++o) {
      const int r = region_of(o);
      if (r >= static_cast<int>(per_region_total.size())) per_region_total.resize(r + 1, 0);
      ++per_region_total[r];
    }
    per_region_seen.assign(per_region_total.size(), 0);
    for (std::size_t o = 0; o < objects.size(); ++o) {
      const int r = region_of(o);
      const int k = ++per_region_seen[r];
      if (r < static_cast<int>(params.region_names.size()) && !params.region_names[r].empty())
        names[o] = params.region_names[r] + (per_region_total[r] > 1 ? " " + std::to_string(k) : "");
      else if (!params.triangle_regions.empty())
        names[o] = title + " region " + std::to_string(r) + " component " + std::to_string(k);
      else
        names[o] = objects.size() > 1 ? title + " component " + std::to_string(k) : title;
    }
  }

  std::string xml;
  xml.reserve(keep.size() * 110 + 4096);
  xml += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  xml += "<model unit=\"millimeter\" xml:lang=\"en-US\" "
         "xmlns=\"http://schemas.microsoft.com/3dmanufacturing/core/2015/02\" xmlns:ctmesh=\"";
  xml += kCtmeshNamespace;
  xml += "\">\n";
  auto metadata = [&](const char* name, const std::string& value) {
    if (value.empty()) return;
    xml += " <metadata name=\"";
    xml += name;
    xml += "\">";
    xml += xml_escape(value);
    xml += "</metadata>\n";
  };
  metadata("Title", title);
  metadata("Application", params.application);
  metadata("CreationDate", report.creation_date);
  metadata("ctmesh:SourceSeries", params.source_series);
  metadata("ctmesh:VoxelSpacing", params.voxel_spacing);
  metadata("ctmesh:CoordinateFrame", "LPS patient frame, millimetres");
  xml += " <resources>\n";

  std::vector<int> local(mesh.vertices.size(), -1);
  std::vector<int> used;
  double volume6 = 0.0;
  for (std::size_t o = 0; o < objects.size(); ++o) {
    used.clear();
    for (int f : objects[o])
      for (int v : mesh.triangles[f])
        if (local[v] < 0) {
          local[v] = static_cast<int>(used.size());
          used.push_back(v);
        }
    xml += "  <object id=\"";
    append_int(xml, static_cast<long long>(o + 1));
    xml += "\" type=\"model\" name=\"";
    xml += xml_escape(names[o]);
    xml += "\">\n   <mesh>\n    <vertices>\n";
    for (int v : used) {
      xml += "     <vertex x=\"";
      append_float(xml, pos[v][0]);
      xml += "\" y=\"";
      append_float(xml, pos[v][1]);
      xml += "\" z=\"";
      append_float(xml, pos[v][2]);
      xml += "\"/>\n";
    }
    xml += "    </vertices>\n    <triangles>\n";
    for (int f : objects[o]) {
      const auto& t = mesh.triangles[f];
      xml += "     <triangle v1=\"";
      append_int(xml, local[t[0]]);
      xml += "\" v2=\"";
      append_int(xml, local[t[1]]);
      xml += "\" v3=\"";
      append_int(xml, local[t[2]]);
      xml += "\"/>\n";
      const Eigen::Vector3d a(pos[t[0]][0], pos[t[0]][1], pos[t[0]][2]);
      const Eigen::Vector3d b(pos[t[1]][0], pos[t[1]][1], pos[t[1]][2]);
      const Eigen::Vector3d c(pos[t[2]][0], pos[t[2]][1], pos[t[2]][2]);
      volume6 += a.dot(b.cross(c));
    }
    xml += "    </triangles>\n   </mesh>\n  </object>\n";
    report.vertices += used.size();
    report.triangles += objects[o].size();
    for (int v : used) local[v] = -1;
  }
  std::size_t build_id = 1;
  if (objects.size() > 1) {
    build_id = objects.size() + 1;
    xml += "  <object id=\"";
    append_int(xml, static_cast<long long>(build_id));
    xml += "\" type=\"model\" name=\"";
    xml += xml_escape(title);
    xml += "\">\n   <components>\n";
    for (std::size_t o = 0; o < objects.size(); ++o) {
      xml += "    <component objectid=\"";
      append_int(xml, static_cast<long long>(o + 1));
      xml += "\"/>\n";
    }
    xml += "   </components>\n  </object>\n";
  }
  xml += " </resources>\n <build>\n  <item objectid=\"";
  append_int(xml, static_cast<long long>(build_id));
  xml += "\"/>\n </build>\n</model>\n";
  report.signed_volume_mm3 = volume6 / 6.0;

  const std::string content_types = kContentTypes;
  const std::string rels = kRels;
  std::string package;
  {
    ZipWriter zip(path);
    zip.add("[Content_Types].xml", content_types, params.deflate_level, mtime);
    zip.add("_rels/.rels", rels, params.deflate_level, mtime);
    zip.add("3D/3dmodel.model", xml, params.deflate_level, mtime);
    package = zip.close();
  }
  write_file_atomically(path, [&](const std::filesystem::path& temp) {
    std::ofstream out(temp, std::ios::binary);
    out.write(package.data(), static_cast<std::streamsize>(package.size()));
    out.close();
    if (!out) throw IoError(path.string() + ": cannot write the 3MF package");
  });
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  report.file_bytes = ec ? 0 : size;
  return report;
}

void write_3mf(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params) {
  ThreeMfParams p;
  p.source_series = params.source_description;
  p.title = params.title;
  p.voxel_spacing = params.voxel_spacing;
  p.creation_date = params.creation_date;
  write_3mf(mesh, path, p);
}

nlohmann::json to_json(const ThreeMfReport& r) {
  return nlohmann::json{{"format", "3mf"},
                        {"objects", r.objects},
                        {"shells", r.shells},
                        {"vertices", r.vertices},
                        {"triangles", r.triangles},
                        {"degenerate_dropped", r.degenerate_dropped},
                        {"signed_volume_mm3", r.signed_volume_mm3},
                        {"file_bytes", r.file_bytes},
                        {"creation_date", r.creation_date}};
}

}  // namespace ctmesh::exporters
