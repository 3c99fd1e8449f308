#include "exporters/export.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <nlohmann/json.hpp>
#include <sstream>
#include <unordered_map>

#include "check/measures.h"
#include "core/errors.h"
#include "exporters/gltf.h"
#include "exporters/obj.h"
#include "exporters/off.h"
#include "exporters/ply.h"
#include "exporters/stl.h"
#include "exporters/threemf.h"

namespace ctmesh::exporters {
namespace {

static_assert(sizeof(float) == 4 && sizeof(double) == 8, "binary writers assume IEEE float32/float64");
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the binary writers (detail::append_le) assume a little-endian host"
#endif

using Writer = void (*)(const TriangleMesh&, const std::filesystem::path&, const ExportParams&);

struct WriterEntry {
  const char* extension;  ///< lower case, with the dot
  Writer write;
};

// The one place to register a format.
constexpr WriterEntry kWriters[] = {
    {".stl", &write_stl},
    {".ply", &write_ply},
    {".obj", &write_obj},
    {".off", &write_off},
    {".3mf", &write_3mf},   // the ExportParams overload
    {".glb", &write_gltf},   // binary glTF
    {".gltf", &write_gltf},  // JSON glTF, buffer embedded as a data URI
};

std::string lower_ext(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

const WriterEntry* find_writer(const std::filesystem::path& path) {
  const std::string ext = lower_ext(path);
  for (const auto& w : kWriters)
    if (ext == w.extension) return &w;
  return nullptr;
}

const WriterEntry& require_writer(const std::filesystem::path& path, const char* who) {
  const WriterEntry* w = find_writer(path);
  if (!w) {
    std::string list;
    for (const auto& e : supported_mesh_extensions()) list += (list.empty() ? "" : ", ") + e;
    const std::string ext = lower_ext(path);
    throw InvalidParameter(std::string(who) + ": " + path.string() + ": unsupported mesh format '" +
                           (ext.empty() ? std::string("(no extension)") : ext) + "' (supported: " + list + ")");
  }
  return *w;
}

/// Welds vertices with bitwise-equal keys (what an STL reader does with float32 positions) and
/// remaps the faces; a face whose corners merge keeps its repeated index (check counts it).
template <class Key, class Hash>
TriangleMesh weld(const TriangleMesh& mesh, const std::vector<Key>& keys, std::vector<int>& first_of) {
  std::unordered_map<Key, int, Hash> index;
  index.reserve(keys.size());
  TriangleMesh out;
  first_of.assign(keys.size(), -1);
  std::vector<int> remap(keys.size(), -1);
  for (std::size_t v = 0; v < keys.size(); ++v) {
    const auto [it, inserted] = index.emplace(keys[v], static_cast<int>(out.vertices.size()));
    if (inserted) {
      out.vertices.push_back(mesh.vertices[v]);
      first_of[v] = static_cast<int>(v);
    }
    remap[v] = it->second;
  }
  out.triangles.reserve(mesh.triangles.size());
  const int nv = static_cast<int>(keys.size());
  for (const auto& t : mesh.triangles) {
    std::array<int, 3> r = t;
    for (int& i : r)
      if (i >= 0 && i < nv) i = remap[static_cast<std::size_t>(i)];
    out.triangles.push_back(r);
  }
  return out;
}

struct Key3 {
  std::uint64_t a, b, c;
  bool operator==(const Key3& o) const { return a == o.a && b == o.b && c == o.c; }
};
struct Key3Hash {
  std::size_t operator()(const Key3& k) const {
    std::uint64_t h = k.a * 0x9e3779b97f4a7c15ULL;
    h ^= k.b + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2);
    h ^= k.c + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2);
    return static_cast<std::size_t>(h);
  }
};

template <class T>
std::uint64_t bits(T x) {
  if (x == T(0)) x = T(0);  // −0 and +0 weld, as in meshio's STL reader
  if constexpr (sizeof(T) == 4) {
    std::uint32_t u;
    std::memcpy(&u, &x, 4);
    return u;
  } else {
    std::uint64_t u;
    std::memcpy(&u, &x, 8);
    return u;
  }
}

/// The counts float32_check() compares.
struct DamageCounts {
  std::size_t degenerate = 0, open = 0, non_manifold = 0, inconsistent = 0;
};

DamageCounts damage(const TriangleMesh& welded) {
  check::CheckParams cp;
  cp.self_intersections = false;
  cp.max_examples = 0;
  const check::CheckReport r = check::check_mesh(welded, cp);
  DamageCounts d;
  d.degenerate = r.degenerate_faces.count + r.topology.repeated_index_faces.count + r.topology.duplicate_faces.count;
  d.open = r.topology.boundary_edges.count;
  d.non_manifold = r.topology.non_manifold_edges.count;
  d.inconsistent = r.topology.inconsistent_edges.count;
  return d;
}

std::size_t added(std::size_t after, std::size_t before) { return after > before ? after - before : 0; }

std::string fmt(double v, const char* f = "%.6g") {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

}  // namespace

void write_mesh(const TriangleMesh& mesh, const std::filesystem::path& path, const ExportParams& params) {
  require_writer(path, "write_mesh").write(mesh, path, params);
}

Float32Check float32_check(const TriangleMesh& mesh, const std::string& format) {
  Float32Check r;
  Eigen::Matrix3d to = Eigen::Matrix3d::Identity();
  if (format == "stl" || format == "3mf") {
    r.frame = "mm";
  } else if (format == "glb" || format == "gltf") {
    to = 0.001 * lps_to_gltf_rotation();
    r.frame = "glTF m (0.001 * M * LPS)";
  } else {
    return r;
  }
  r.applies = true;
  const Eigen::Matrix3d back = to.inverse();
  const std::size_t nv = mesh.vertices.size();
  TriangleMesh rounded;
  rounded.vertices.resize(nv);
  rounded.triangles = mesh.triangles;
  std::vector<Key3> fkeys(nv), dkeys(nv);
  for (std::size_t v = 0; v < nv; ++v) {
    const Eigen::Vector3d& p = mesh.vertices[v];
    const Eigen::Vector3d g = to * p;
    const Eigen::Vector3f f = g.cast<float>();
    fkeys[v] = {bits(f[0]), bits(f[1]), bits(f[2])};
    dkeys[v] = {bits(p[0]), bits(p[1]), bits(p[2])};
    rounded.vertices[v] = back * f.cast<double>();
    const double err = (rounded.vertices[v] - p).cwiseAbs().maxCoeff();
    if (std::isfinite(err)) r.max_rounding_error_mm = std::max(r.max_rounding_error_mm, err);
  }
  // Only vertices that a face uses matter to a reader.
  std::vector<std::uint8_t> used(nv, 0);
  for (const auto& t : mesh.triangles)
    for (int i : t)
      if (i >= 0 && static_cast<std::size_t>(i) < nv) used[static_cast<std::size_t>(i)] = 1;
  std::vector<int> first_d, first_f;
  const TriangleMesh welded_original = weld<Key3, Key3Hash>(mesh, dkeys, first_d);
  const TriangleMesh welded_rounded = weld<Key3, Key3Hash>(rounded, fkeys, first_f);
  {
    // A merge is new when two used vertices with different double positions share a float key.
    std::unordered_map<Key3, std::size_t, Key3Hash> first;
    for (std::size_t v = 0; v < nv; ++v) {
      if (!used[v]) continue;
      const auto [it, inserted] = first.emplace(fkeys[v], v);
      if (!inserted && !(dkeys[it->second] == dkeys[v])) ++r.merged_vertices;
    }
  }
  const DamageCounts before = damage(welded_original);
  const DamageCounts after = damage(welded_rounded);
  r.degenerate_faces_added = added(after.degenerate, before.degenerate);
  r.open_edges_added = added(after.open, before.open);
  r.non_manifold_edges_added = added(after.non_manifold, before.non_manifold);
  r.inconsistent_edges_added = added(after.inconsistent, before.inconsistent);
  return r;
}

ExportReport export_mesh(const TriangleMesh& input, const std::filesystem::path& path, const ExportParams& params,
                         ExportReport* out) {
  ExportReport local;
  ExportReport& rep = out ? *out : local;
  rep = ExportReport{};
  require_writer(path, "export_mesh");
  const std::string ext = lower_ext(path);
  rep.format = ext.substr(1);
  rep.ascii = rep.format == "gltf" || rep.format == "obj" || rep.format == "off" ||
              (params.ascii && (rep.format == "stl" || rep.format == "ply"));
  rep.path = path;
  rep.vertices = input.vertices.size();
  rep.triangles = input.triangles.size();
  rep.gate_profile = params.gate;
  if (!params.vertex_colors.empty()) {
    if (params.vertex_colors.size() != input.vertices.size())
      throw InvalidParameter("ExportParams.vertex_colors has " + std::to_string(params.vertex_colors.size()) +
                             " entries for " + std::to_string(input.vertices.size()) + " vertices");
    for (std::size_t i = 0; i < params.vertex_colors.size(); ++i)
      for (float c : params.vertex_colors[i])
        if (!(c >= 0.0f && c <= 1.0f))
          throw InvalidParameter("ExportParams.vertex_colors[" + std::to_string(i) + "] has a component outside [0, 1]");
  }
  rep.has_colors = !params.vertex_colors.empty() && (rep.format == "glb" || rep.format == "gltf" ||
                                                     rep.format == "ply" || rep.format == "obj");

  ExportParams wp = params;
  TriangleMesh recentred;
  const TriangleMesh* mesh = &input;
  if (params.recenter) {
    const check::BoundingBox box = check::bounding_box(input);
    rep.recentred = true;
    rep.offset_mm = -box.centre_mm();
    recentred = input;
    for (auto& v : recentred.vertices) v += rep.offset_mm;
    mesh = &recentred;
    std::string note = "recentred: scanner frame + (" + fmt(rep.offset_mm.x()) + ", " + fmt(rep.offset_mm.y()) + ", " +
                       fmt(rep.offset_mm.z()) + ") mm";
    wp.source_description = wp.source_description.empty() ? note : wp.source_description + "; " + note;
  }

  if (params.gate != GateProfile::none) {
    const check::CheckReport cr = check::check_mesh(*mesh);
    rep.gate_run = true;
    rep.gate = check::apply_gate(
        cr, check::GateParams::for_profile(params.gate == GateProfile::fem ? check::Profile::kFem : check::Profile::kPrint));
    rep.area_mm2 = cr.area_mm2;
    rep.volume_mm3 = cr.volume_mm3;
  } else {
    rep.area_mm2 = check::surface_area_mm2(*mesh);
    rep.volume_mm3 = check::signed_volume_mm3(*mesh);
  }
  rep.float32 = float32_check(*mesh, rep.format);

  if (rep.gate_run && !rep.gate.passed) {
    const check::Violation& v = rep.gate.violations.front();
    rep.refusal = "the mesh fails the " + to_string(params.gate) + " gate (" + v.rule + ": " + v.message + ")";
    if (rep.gate.violations.size() > 1)
      rep.refusal += " and " + std::to_string(rep.gate.violations.size() - 1) + " more rule(s)";
  } else if (rep.gate_run && !rep.float32.passed()) {
    const Float32Check& f = rep.float32;
    rep.refusal = "rounding the vertices to float32 (as " + rep.format + " stores them) breaks the mesh: " +
                  std::to_string(f.merged_vertices) + " vertices merge, " + std::to_string(f.degenerate_faces_added) +
                  " faces degenerate, " + std::to_string(f.open_edges_added) + " open edges, " +
                  std::to_string(f.non_manifold_edges_added) + " non-manifold edges, " +
                  std::to_string(f.inconsistent_edges_added) +
                  " misoriented edges appear (features below the float32 resolution; use .ply/.obj, which keep "
                  "double precision, or --recenter)";
  }
  if (!rep.refusal.empty()) throw GateFailed(path.string() + ": not written: " + rep.refusal);

  write_mesh(*mesh, path, wp);
  rep.written = true;
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  rep.bytes = ec ? 0 : size;
  return rep;
}

std::string to_string(GateProfile profile) {
  switch (profile) {
    case GateProfile::print: return "print";
    case GateProfile::fem: return "fem";
    case GateProfile::none: return "none";
  }
  return "?";
}

GateProfile parse_gate_profile(const std::string& name) {
  if (name == "print") return GateProfile::print;
  if (name == "fem") return GateProfile::fem;
  if (name == "none") return GateProfile::none;
  throw InvalidParameter("gate profile '" + name + "' is not one of print, fem, none");
}

nlohmann::json to_json(const Float32Check& f) {
  return {{"applies", f.applies},
          {"frame", f.frame},
          {"passed", f.passed()},
          {"merged_vertices", f.merged_vertices},
          {"degenerate_faces_added", f.degenerate_faces_added},
          {"open_edges_added", f.open_edges_added},
          {"non_manifold_edges_added", f.non_manifold_edges_added},
          {"inconsistent_edges_added", f.inconsistent_edges_added},
          {"max_rounding_error_mm", f.max_rounding_error_mm}};
}

nlohmann::json to_json(const ExportReport& r) {
  nlohmann::json j{{"format", r.format},
                   {"ascii", r.ascii},
                   {"path", r.path.string()},
                   {"written", r.written},
                   {"bytes", r.bytes},
                   {"vertices", r.vertices},
                   {"triangles", r.triangles},
                   {"gate_profile", to_string(r.gate_profile)},
                   {"gate", r.gate_run ? check::to_json(r.gate) : nlohmann::json(nullptr)},
                   {"area_mm2", r.area_mm2},
                   {"volume_mm3", r.volume_mm3},
                   {"float32", to_json(r.float32)},
                   {"recentred", r.recentred},
                   {"offset_mm", {r.offset_mm.x(), r.offset_mm.y(), r.offset_mm.z()}},
                   {"has_colors", r.has_colors}};
  if (!r.refusal.empty()) j["refusal"] = r.refusal;
  return j;
}

std::string format_report(const ExportReport& r) {
  std::ostringstream h;
  if (r.written)
    h << "wrote " << r.path.string() << " (" << r.format << (r.ascii && r.format != "gltf" ? " ascii" : "") << ", "
      << r.bytes << " bytes, " << r.vertices << " vertices, " << r.triangles << " triangles"
      << (r.has_colors ? ", vertex colours" : "") << ")\n";
  else
    h << "NOT written " << r.path.string() << ": " << r.refusal << "\n";
  h << "  gate      " << (r.gate_run ? to_string(r.gate_profile) + (r.gate.passed ? " passed" : " FAILED") : "none (not checked)")
    << "; area " << fmt(r.area_mm2, "%.1f") << " mm2, volume " << fmt(r.volume_mm3, "%.1f") << " mm3\n";
  if (r.gate_run)
    for (const auto& v : r.gate.violations) h << "  FAILED    " << v.rule << ": " << v.message << "\n";
  if (r.float32.applies)
    h << "  float32   " << (r.float32.passed() ? "ok" : "BROKEN") << " (" << r.float32.frame << "): "
      << r.float32.merged_vertices << " merged vertices, " << r.float32.degenerate_faces_added << " new degenerate faces, "
      << r.float32.open_edges_added << " new open edges; max rounding " << fmt(r.float32.max_rounding_error_mm, "%.3g")
      << " mm\n";
  else
    h << "  float32   n/a (" << r.format << " keeps double precision)\n";
  if (r.recentred)
    h << "  recentred offset (" << fmt(r.offset_mm.x()) << ", " << fmt(r.offset_mm.y()) << ", " << fmt(r.offset_mm.z())
      << ") mm added to the scanner coordinates\n";
  return h.str();
}

std::vector<std::string> supported_mesh_extensions() {
  std::vector<std::string> out;
  for (const auto& w : kWriters) out.emplace_back(w.extension);
  return out;
}

bool is_supported_mesh_path(const std::filesystem::path& path) { return find_writer(path) != nullptr; }

}  // namespace ctmesh::exporters
