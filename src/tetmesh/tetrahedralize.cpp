#include "tetmesh/tetrahedralize.h"

#include <tetgen.h>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <sstream>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <csignal>
#include <optional>

#include "check/measures.h"
#include "core/child_process.h"
#include "core/errors.h"
#include "core/timer.h"

namespace ctmesh::tetmesh {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string tetgen_reason(int code) {
  switch (code) {
    case 1: return "out of memory";
    case 2: return "internal error";
    case 3: return "the surface intersects itself";
    case 4: return "a very small input feature (below TetGen's tolerance) was found";
    case 5: return "two nearly coincident facets were found (near self-intersection)";
    case 10: return "the input is invalid";
    default: return "unknown failure";
  }
}

// Switch string, e.g. "pq1.414/0a0.5YAQ": p = piecewise linear complex input,
// q = quality bound, a = volume bound, Y = keep boundary, A = region attributes, Q = quiet,
// n = neighbour list (for the boundary faces).
std::string make_switches(const TetParams& p) {
  std::ostringstream s;
  s.imbue(std::locale::classic());
  s << "pq" << p.radius_edge_ratio;
  if (p.min_dihedral_deg > 0) s << "/" << p.min_dihedral_deg;
  if (p.max_volume_mm3 > 0) s << "a" << p.max_volume_mm3;
  if (p.preserve_surface) s << "Y";
  s << "AQn";
  return s.str();
}

// Outward face opposite corner i of a positively oriented tet (a, b, c, d).
std::array<int, 3> face_opposite(const std::array<int, 4>& t, int i) {
  switch (i) {
    case 0: return {t[1], t[2], t[3]};
    case 1: return {t[0], t[3], t[2]};
    case 2: return {t[0], t[1], t[3]};
    default: return {t[0], t[2], t[1]};
  }
}

// Boundary faces from TetGen's neighbour list (-n: neighbour i is opposite corner i, -1 on
// the boundary), in the order of the owning tet: linear time, no face hashing (which took
// ~20 s for a million tets). `kept[t]` false = tet t was dropped (a cavity), so its faces
// with kept tets are boundary too. Tet indices in `neighbours` are the pre-compaction ones.
void find_boundary(TetMesh& mesh, const std::vector<int>& neighbours, const std::vector<int>& old_to_new) {
  mesh.boundary_faces.clear();
  mesh.boundary_face_tet.clear();
  const std::size_t old_tets = old_to_new.size();
  for (std::size_t old = 0; old < old_tets; ++old) {
    const int t = old_to_new[old];
    if (t < 0) continue;
    for (int i = 0; i < 4; ++i) {
      const int n = neighbours[4 * old + static_cast<std::size_t>(i)];
      if (n >= 0 && static_cast<std::size_t>(n) < old_tets && old_to_new[static_cast<std::size_t>(n)] >= 0) continue;
      mesh.boundary_faces.push_back(face_opposite(mesh.tets[static_cast<std::size_t>(t)], i));
      mesh.boundary_face_tet.push_back(t);
    }
  }
}

// What the TetGen child process sends back.
struct RawTetResult {
  std::vector<double> points;      // 3 per node
  std::vector<int> tets;           // 4 per tet
  std::vector<int> neighbours;     // 4 per tet: the tet opposite each corner, -1 on the boundary
  std::vector<double> attributes;  // 1 per tet, or empty
};

// Child side: run TetGen, then send [status][npoints][ntets][nattr] and the arrays.
int tetgen_child(int fd, tetgenio& in, const std::string& switches) {
  std::vector<char> sw(switches.begin(), switches.end());  // TetGen takes a mutable char*
  sw.push_back('\0');
  tetgenio out;
  std::int64_t header[4] = {0, 0, 0, 0};
  try {
    ::tetrahedralize(sw.data(), &in, &out);
  } catch (int code) {
    header[0] = code == 0 ? -1 : code;
    write_all(fd, header, sizeof header);
    return 0;
  } catch (...) {
    header[0] = 2;
    write_all(fd, header, sizeof header);
    return 0;
  }
  header[1] = out.numberofpoints;
  header[2] = out.numberoftetrahedra;
  header[3] = out.numberoftetrahedronattributes > 0 ? 1 : 0;
  bool ok = write_all(fd, header, sizeof header);
  ok = ok && write_all(fd, out.pointlist, sizeof(double) * 3 * static_cast<std::size_t>(out.numberofpoints));
  for (int t = 0; ok && t < out.numberoftetrahedra; ++t)
    ok = write_all(fd, out.tetrahedronlist + static_cast<std::size_t>(t) * static_cast<std::size_t>(out.numberofcorners),
                   sizeof(int) * 4);
  ok = ok && out.neighborlist != nullptr &&
       write_all(fd, out.neighborlist, sizeof(int) * 4 * static_cast<std::size_t>(out.numberoftetrahedra));
  for (int t = 0; ok && header[3] && t < out.numberoftetrahedra; ++t)
    ok = write_all(fd, out.tetrahedronattributelist + static_cast<std::size_t>(t) * static_cast<std::size_t>(out.numberoftetrahedronattributes),
                   sizeof(double));
  return ok ? 0 : 1;
}

RawTetResult run_tetgen_isolated(tetgenio& in, const std::string& switches) {
  // TetGen's own console output (even with Q it prints warnings) must not mix with ours.
  ChildOptions options;
  options.silence_stdout = true;
  const std::optional<ChildResult> child = run_in_child([&](int fd) { return tetgen_child(fd, in, switches); }, options);
  if (!child) throw ExternalToolError(std::string("cannot start TetGen: ") + std::strerror(errno));
  if (!child->exited) {
    if (child->signal == SIGINT || child->signal == SIGTERM) throw Interrupted("interrupted while TetGen was running");
    throw ExternalToolError("TetGen crashed (signal " + std::to_string(child->signal) +
                            "); the surface is probably self-intersecting or degenerate: run 'ctmesh check --profile fem'");
  }
  const std::string& bytes = child->output;
  std::int64_t header[4];
  if (bytes.size() < sizeof header) throw ExternalToolError("TetGen ended without a result");
  std::memcpy(header, bytes.data(), sizeof header);
  if (header[0] != 0)
    throw ExternalToolError("TetGen failed (code " + std::to_string(header[0]) + "): " + tetgen_reason(static_cast<int>(header[0])));
  const auto np = static_cast<std::size_t>(header[1]);
  const auto nt = static_cast<std::size_t>(header[2]);
  const std::size_t expected =
      sizeof header + np * 3 * sizeof(double) + 2 * nt * 4 * sizeof(int) + (header[3] ? nt * sizeof(double) : 0);
  if (header[1] < 0 || header[2] < 0 || bytes.size() != expected)
    throw ExternalToolError("TetGen's result was truncated (exit status " + std::to_string(child->exit_code) + ")");
  if (nt == 0 || np == 0) throw ExternalToolError("TetGen produced no tetrahedra (is the surface closed and outward oriented?)");
  RawTetResult raw;
  const char* p = bytes.data() + sizeof header;
  raw.points.resize(np * 3);
  std::memcpy(raw.points.data(), p, raw.points.size() * sizeof(double));
  p += raw.points.size() * sizeof(double);
  raw.tets.resize(nt * 4);
  std::memcpy(raw.tets.data(), p, raw.tets.size() * sizeof(int));
  p += raw.tets.size() * sizeof(int);
  raw.neighbours.resize(nt * 4);
  std::memcpy(raw.neighbours.data(), p, raw.neighbours.size() * sizeof(int));
  p += raw.neighbours.size() * sizeof(int);
  if (header[3]) {
    raw.attributes.resize(nt);
    std::memcpy(raw.attributes.data(), p, nt * sizeof(double));
  }
  return raw;
}

// Generalised winding number of a closed oriented surface at p (Jacobson et al. 2013): the
// sum of the signed solid angles of its triangles (Van Oosterom & Strackee 1983) over 4 pi.
// 1 inside the solid, 0 outside and inside a cavity (an inward shell cancels its outer shell).
double winding_number(const TriangleMesh& surface, const Eigen::Vector3d& p) {
  double sum = 0;
  for (const auto& t : surface.triangles) {
    const Eigen::Vector3d a = surface.vertices[static_cast<std::size_t>(t[0])] - p;
    const Eigen::Vector3d b = surface.vertices[static_cast<std::size_t>(t[1])] - p;
    const Eigen::Vector3d c = surface.vertices[static_cast<std::size_t>(t[2])] - p;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double num = a.dot(b.cross(c));
    const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    sum += 2.0 * std::atan2(num, den);
  }
  return sum / (4.0 * kPi);
}

// TetGen fills every region bounded by facets, cavities included. Drops the tets of the
// regions whose winding number is 0 (sampled at the centroid of the region's largest tet),
// renumbers the remaining regions from 1 and drops the nodes no tet uses any more.
// old_to_new[t] = new index of tet t, or -1 when it was dropped.
std::size_t remove_cavity_regions(const TriangleMesh& surface, TetMesh& mesh, std::vector<int>& old_to_new) {
  old_to_new.resize(mesh.tets.size());
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) old_to_new[t] = static_cast<int>(t);
  int regions = 0;
  for (int r : mesh.tet_region) regions = std::max(regions, r);
  if (regions < 2) return 0;  // a cavity needs an outer shell around it: at least two regions
  std::vector<double> best(static_cast<std::size_t>(regions) + 1, -1.0);
  std::vector<std::size_t> sample(static_cast<std::size_t>(regions) + 1, 0);
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    const auto& q = mesh.tets[t];
    const double v = tet_signed_volume(mesh.nodes[q[0]], mesh.nodes[q[1]], mesh.nodes[q[2]], mesh.nodes[q[3]]);
    const auto r = static_cast<std::size_t>(mesh.tet_region[t]);
    if (v > best[r]) best[r] = v, sample[r] = t;
  }
  std::vector<int> new_id(static_cast<std::size_t>(regions) + 1, 0);
  int kept = 0;
  std::size_t removed = 0;
  for (int r = 1; r <= regions; ++r) {
    if (best[static_cast<std::size_t>(r)] < 0) continue;
    const auto& q = mesh.tets[sample[static_cast<std::size_t>(r)]];
    const Eigen::Vector3d c = 0.25 * (mesh.nodes[q[0]] + mesh.nodes[q[1]] + mesh.nodes[q[2]] + mesh.nodes[q[3]]);
    if (winding_number(surface, c) > 0.5) new_id[static_cast<std::size_t>(r)] = ++kept;
    else ++removed;
  }
  if (!removed) return 0;
  std::vector<int> node_id(mesh.nodes.size(), -1);
  std::size_t out = 0;
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    const int r = new_id[static_cast<std::size_t>(mesh.tet_region[t])];
    old_to_new[t] = r ? static_cast<int>(out) : -1;
    if (!r) continue;
    mesh.tets[out] = mesh.tets[t];
    mesh.tet_region[out] = r;
    for (int v : mesh.tets[out]) node_id[static_cast<std::size_t>(v)] = 0;
    ++out;
  }
  mesh.tets.resize(out);
  mesh.tet_region.resize(out);
  std::size_t nodes = 0;
  for (std::size_t i = 0; i < mesh.nodes.size(); ++i)
    if (node_id[i] == 0) {
      node_id[i] = static_cast<int>(nodes);
      mesh.nodes[nodes++] = mesh.nodes[i];
    }
  mesh.nodes.resize(nodes);
  for (auto& q : mesh.tets)
    for (int& v : q) v = node_id[static_cast<std::size_t>(v)];
  return removed;
}

}  // namespace

void TetParams::validate() const {
  auto bad = [](const std::string& field, double v, const std::string& range) {
    std::ostringstream s;
    s << "TetParams." << field << " = " << v << " is outside " << range;
    throw InvalidParameter(s.str());
  };
  if (!(radius_edge_ratio >= 1.0 && radius_edge_ratio <= 10.0)) bad("radius_edge_ratio", radius_edge_ratio, "[1, 10]");
  if (!(min_dihedral_deg >= 0.0 && min_dihedral_deg <= 30.0)) bad("min_dihedral_deg", min_dihedral_deg, "[0, 30]");
  if (!(max_volume_mm3 >= 0.0) || !std::isfinite(max_volume_mm3)) bad("max_volume_mm3", max_volume_mm3, "[0, inf)");
}

TetQuality tet_quality(const TetMesh& mesh) {
  TetQuality q;
  q.nodes = mesh.nodes.size();
  q.tets = mesh.tets.size();
  q.radius_edge_histogram.assign(21, 0);
  q.dihedral_histogram.assign(18, 0);
  if (mesh.tets.empty()) return q;
  q.radius_edge_min = q.dihedral_min_deg = q.volume_min_mm3 = std::numeric_limits<double>::infinity();
  q.radius_edge_max = q.dihedral_max_deg = q.volume_max_mm3 = -std::numeric_limits<double>::infinity();
  double ratio_sum = 0;
  for (const auto& t : mesh.tets) {
    const Eigen::Vector3d& a = mesh.nodes[t[0]];
    const Eigen::Vector3d& b = mesh.nodes[t[1]];
    const Eigen::Vector3d& c = mesh.nodes[t[2]];
    const Eigen::Vector3d& d = mesh.nodes[t[3]];
    const double vol = tet_signed_volume(a, b, c, d);
    q.volume_sum_mm3 += vol;
    q.volume_min_mm3 = std::min(q.volume_min_mm3, vol);
    q.volume_max_mm3 = std::max(q.volume_max_mm3, vol);
    if (vol <= 0) ++q.nonpositive_tets;
    // Circumradius from the edge vectors at a: |u^2 (v x w) + v^2 (w x u) + w^2 (u x v)| / (12 V).
    const Eigen::Vector3d u = b - a, v = c - a, w = d - a;
    const double radius = (u.squaredNorm() * v.cross(w) + v.squaredNorm() * w.cross(u) + w.squaredNorm() * u.cross(v)).norm() /
                          (12.0 * std::abs(vol));
    const double shortest = std::sqrt(std::min({u.squaredNorm(), v.squaredNorm(), w.squaredNorm(), (c - b).squaredNorm(),
                                                (d - b).squaredNorm(), (d - c).squaredNorm()}));
    const double ratio = vol != 0 && shortest > 0 ? radius / shortest : std::numeric_limits<double>::infinity();
    q.radius_edge_min = std::min(q.radius_edge_min, ratio);
    q.radius_edge_max = std::max(q.radius_edge_max, ratio);
    ratio_sum += std::isfinite(ratio) ? ratio : 0.0;
    // Clamped as a double first: a sliver's ratio (6e14 on TotalSegmentator) is beyond int.
    const int bin = std::isfinite(ratio) ? static_cast<int>(std::clamp((ratio - 0.6) / 0.1, 0.0, 20.0)) : 20;
    ++q.radius_edge_histogram[static_cast<std::size_t>(bin)];
    // Dihedral angle at each edge = pi - angle between the outward normals of its two faces.
    const std::array<Eigen::Vector3d, 4> p{a, b, c, d};
    std::array<Eigen::Vector3d, 4> n;  // n[i]: outward normal of the face opposite vertex i
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector3d& o = p[i];
      const Eigen::Vector3d& f0 = p[(i + 1) % 4];
      const Eigen::Vector3d& f1 = p[(i + 2) % 4];
      const Eigen::Vector3d& f2 = p[(i + 3) % 4];
      Eigen::Vector3d nn = (f1 - f0).cross(f2 - f0);
      if (nn.dot(o - f0) > 0) nn = -nn;
      const double len = nn.norm();
      n[i] = len > 0 ? Eigen::Vector3d(nn / len) : Eigen::Vector3d::Zero();
    }
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) {
        const double cosang = std::clamp(-n[i].dot(n[j]), -1.0, 1.0);
        const double deg = std::acos(cosang) * 180.0 / kPi;
        q.dihedral_min_deg = std::min(q.dihedral_min_deg, deg);
        q.dihedral_max_deg = std::max(q.dihedral_max_deg, deg);
        ++q.dihedral_histogram[static_cast<std::size_t>(std::clamp(static_cast<int>(deg / 10.0), 0, 17))];
      }
  }
  q.radius_edge_mean = ratio_sum / static_cast<double>(mesh.tets.size());
  return q;
}

TetResult tetrahedralize(const TriangleMesh& surface, const TetParams& params) {
  params.validate();
  if (surface.triangles.empty()) throw InvalidInput("tetrahedralize: the surface has no triangles");
  Stopwatch clock;
  TetResult result;
  TetReport& report = result.report;
  report.switches = make_switches(params);
  report.surface_triangles = surface.triangles.size();
  report.surface_volume_mm3 = check::signed_volume_mm3(surface);

  tetgenio in;
  in.firstnumber = 0;
  in.numberofpoints = static_cast<int>(surface.vertices.size());
  in.pointlist = new REAL[static_cast<std::size_t>(in.numberofpoints) * 3];
  for (std::size_t i = 0; i < surface.vertices.size(); ++i)
    for (int c = 0; c < 3; ++c) in.pointlist[3 * i + static_cast<std::size_t>(c)] = surface.vertices[i][c];
  in.numberoffacets = static_cast<int>(surface.triangles.size());
  in.facetlist = new tetgenio::facet[surface.triangles.size()];
  for (std::size_t f = 0; f < surface.triangles.size(); ++f) {
    tetgenio::facet& facet = in.facetlist[f];
    tetgenio::init(&facet);
    facet.numberofpolygons = 1;
    facet.polygonlist = new tetgenio::polygon[1];
    tetgenio::init(&facet.polygonlist[0]);
    facet.polygonlist[0].numberofvertices = 3;
    facet.polygonlist[0].vertexlist = new int[3];
    for (int c = 0; c < 3; ++c) {
      const int v = surface.triangles[f][static_cast<std::size_t>(c)];
      if (v < 0 || v >= in.numberofpoints)
        throw InvalidInput("tetrahedralize: triangle " + std::to_string(f) + " has a vertex index out of range");
      facet.polygonlist[0].vertexlist[c] = v;
    }
  }

  // TetGen 1.5 crashes (segfaults) on some invalid inputs instead of throwing, and
  // may call exit(). It therefore runs in a forked child process that streams its
  // result back through a pipe; a crash becomes an ExternalToolError, never ours.
  Stopwatch step;
  const RawTetResult raw = run_tetgen_isolated(in, report.switches);
  report.seconds_tetgen = step.seconds();
  step.restart();

  TetMesh& mesh = result.mesh;
  mesh.nodes.resize(raw.points.size() / 3);
  for (std::size_t i = 0; i < mesh.nodes.size(); ++i)
    mesh.nodes[i] = {raw.points[3 * i], raw.points[3 * i + 1], raw.points[3 * i + 2]};
  const std::size_t ntets = raw.tets.size() / 4;
  mesh.tets.resize(ntets);
  mesh.tet_region.assign(ntets, 1);
  std::vector<int> neighbours = raw.neighbours;
  std::map<long, int> region_ids;  // TetGen attribute -> dense id from 1, in order of first appearance
  for (std::size_t t = 0; t < ntets; ++t) {
    std::array<int, 4> tet{raw.tets[4 * t], raw.tets[4 * t + 1], raw.tets[4 * t + 2], raw.tets[4 * t + 3]};
    for (int v : tet)
      if (v < 0 || static_cast<std::size_t>(v) >= mesh.nodes.size())
        throw ExternalToolError("TetGen returned a tetrahedron with a node index out of range");
    if (tet_signed_volume(mesh.nodes[tet[0]], mesh.nodes[tet[1]], mesh.nodes[tet[2]], mesh.nodes[tet[3]]) < 0) {
      std::swap(tet[2], tet[3]);
      std::swap(neighbours[4 * t + 2], neighbours[4 * t + 3]);  // neighbour i is opposite corner i
      ++report.inverted_from_tetgen;
    }
    mesh.tets[t] = tet;
    if (!raw.attributes.empty()) {
      const long attr = std::lround(raw.attributes[t]);
      auto [it, inserted] = region_ids.emplace(attr, static_cast<int>(region_ids.size()) + 1);
      mesh.tet_region[t] = it->second;
    }
  }
  std::vector<int> old_to_new;
  report.cavity_regions_removed = remove_cavity_regions(surface, mesh, old_to_new);
  report.regions = std::max<std::size_t>(1, region_ids.size() - report.cavity_regions_removed);
  if (report.cavity_regions_removed && mesh.tets.empty())
    throw ExternalToolError("TetGen produced tetrahedra only inside cavities (is the surface outward oriented?)");
  find_boundary(mesh, neighbours, old_to_new);
  report.boundary_faces = mesh.boundary_faces.size();
  report.seconds_boundary = step.seconds();
  step.restart();
  report.quality = tet_quality(mesh);
  report.seconds_quality = step.seconds();
  if (report.surface_volume_mm3 != 0)
    report.volume_relative_difference =
        (report.quality.volume_sum_mm3 - report.surface_volume_mm3) / report.surface_volume_mm3;
  report.seconds = clock.seconds();
  return result;
}

nlohmann::json to_json(const TetQuality& q) {
  return {{"nodes", q.nodes},
          {"tets", q.tets},
          {"radius_edge", {{"min", q.radius_edge_min}, {"mean", q.radius_edge_mean}, {"max", q.radius_edge_max},
                           {"histogram_from", 0.6}, {"histogram_bin", 0.1}, {"histogram", q.radius_edge_histogram}}},
          {"dihedral_deg", {{"min", q.dihedral_min_deg}, {"max", q.dihedral_max_deg}, {"histogram_bin", 10.0},
                            {"histogram", q.dihedral_histogram}}},
          {"volume_mm3", {{"min", q.volume_min_mm3}, {"max", q.volume_max_mm3}, {"sum", q.volume_sum_mm3}}},
          {"nonpositive_tets", q.nonpositive_tets}};
}

nlohmann::json to_json(const TetReport& r) {
  return {{"switches", r.switches},
          {"quality", to_json(r.quality)},
          {"surface_triangles", r.surface_triangles},
          {"boundary_faces", r.boundary_faces},
          {"regions", r.regions},
          {"inverted_from_tetgen", r.inverted_from_tetgen},
          {"surface_volume_mm3", r.surface_volume_mm3},
          {"volume_relative_difference", r.volume_relative_difference},
          {"cavity_regions_removed", r.cavity_regions_removed},
          {"seconds", r.seconds},
          {"seconds_tetgen", r.seconds_tetgen},
          {"seconds_boundary", r.seconds_boundary},
          {"seconds_quality", r.seconds_quality}};
}

}  // namespace ctmesh::tetmesh
