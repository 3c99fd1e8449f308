// repair_mesh(): check, fix the first kind of defect found, check again. One kind per round keeps
// every fix simple (it reads indices of a fresh report) and makes the order of fixes explicit.
// Faces keep their order through every fix (removals compact, additions append), and merged or
// removed vertices are only dropped at the end, so that the result is a function of the input.
#include "repair/repair.h"
#include "core/stats.h"

#include "check/edge_table.h"
#include "check/measures.h"
#include "core/errors.h"
#include "core/timer.h"
#include "repair/hole_filling.h"
#include "repair/local_check.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <numeric>
#include <optional>
#include <set>
#include <sstream>
#include <unordered_map>
#include <utility>

namespace ctmesh::repair {

void RepairParams::validate() const {
  auto bad = [](const std::string& field, double v, const std::string& range) {
    throw InvalidParameter("RepairParams::" + field + " must be " + range + ", got " + std::to_string(v));
  };
  if (!(merge_tolerance_mm >= 0 && std::isfinite(merge_tolerance_mm))) bad("merge_tolerance_mm", merge_tolerance_mm, ">= 0");
  if (!(max_hole_perimeter_mm >= 0 && !std::isnan(max_hole_perimeter_mm)))
    bad("max_hole_perimeter_mm", max_hole_perimeter_mm, ">= 0");
  if (!(min_component_volume_mm3 >= 0 && std::isfinite(min_component_volume_mm3)))
    bad("min_component_volume_mm3", min_component_volume_mm3, ">= 0");
  if (!(min_component_fraction >= 0 && min_component_fraction < 1))
    bad("min_component_fraction", min_component_fraction, "in [0, 1)");
  if (max_self_intersection_rounds < 0 || max_self_intersection_rounds > 20)
    bad("max_self_intersection_rounds", max_self_intersection_rounds, "in [0, 20]");
  if (neighbourhood_rings < 0 || neighbourhood_rings > 10) bad("neighbourhood_rings", neighbourhood_rings, "in [0, 10]");
  if (!(min_radius_ratio >= 0 && min_radius_ratio <= 0.5)) bad("min_radius_ratio", min_radius_ratio, "in [0, 0.5]");
  if (!(min_angle_deg >= 0 && min_angle_deg <= 30)) bad("min_angle_deg", min_angle_deg, "in [0, 30]");
  if (!(shape_radius_ratio >= 0 && shape_radius_ratio <= 0.5)) bad("shape_radius_ratio", shape_radius_ratio, "in [0, 0.5]");
  if (fairing_iterations < 0 || fairing_iterations > 1000) bad("fairing_iterations", fairing_iterations, "in [0, 1000]");
  check.validate();
}

namespace {

using check::CheckReport;
using check::Finding;

std::pair<int, int> key(int a, int b) { return a < b ? std::make_pair(a, b) : std::make_pair(b, a); }

// The faces of a mesh with valid indices whose radius ratio is below `bound`.
std::vector<int> faces_below_radius_ratio(const TriangleMesh& m, double bound) {
  std::vector<int> faces;
  for (std::size_t f = 0; f < m.triangles.size(); ++f) {
    const auto& t = m.triangles[f];
    if (check::radius_ratio(m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]) < bound) faces.push_back(static_cast<int>(f));
  }
  return faces;
}

struct EdgeHash {
  std::size_t operator()(const std::pair<int, int>& e) const {
    return std::hash<long long>()((static_cast<long long>(e.first) << 32) ^ static_cast<unsigned>(e.second));
  }
};

// Vertex → faces over all faces (every face is valid once the first fixes have run).
struct VertexFaces {
  std::vector<int> offset, faces;
  VertexFaces(const TriangleMesh& m) {
    std::vector<std::uint8_t> use(m.triangles.size(), 0);
    for (std::size_t f = 0; f < m.triangles.size(); ++f) use[f] = check::detail::face_is_valid(m.triangles[f], m.vertices.size());
    check::detail::build_vertex_faces(m, use, offset, faces);
  }
  template <class F>
  void each(int v, F&& f) const {
    for (int k = offset[v]; k < offset[v + 1]; ++k) f(faces[k]);
  }
};

bool has(const std::array<int, 3>& t, int v) { return t[0] == v || t[1] == v || t[2] == v; }

// Removes faces with dead[f] set, keeping the order of the others; returns how many.
std::size_t remove_faces(TriangleMesh& m, const std::vector<std::uint8_t>& dead) {
  std::size_t out = 0, removed = 0;
  for (std::size_t f = 0; f < m.triangles.size(); ++f) {
    if (dead[f]) {
      ++removed;
      continue;
    }
    m.triangles[out++] = m.triangles[f];
  }
  m.triangles.resize(out);
  return removed;
}

std::vector<int> all_faces(const Finding& f, int slot = 0) {
  std::vector<int> out;
  for (const auto& l : f.examples)
    if (l.faces[slot] >= 0) out.push_back(l.faces[slot]);
  return out;
}

// The report as check_mesh() makes it with at most `max_examples` examples per finding, from
// one made with more: every finding keeps its first ones (the positions of intersecting pairs
// are computed only for the examples kept, and those are the same).
CheckReport truncated(CheckReport r, std::size_t max_examples) {
  const auto cut = [max_examples](Finding& f) {
    if (f.examples.size() > max_examples) f.examples.resize(max_examples);
  };
  for (Finding* f : {&r.non_finite_vertices, &r.duplicate_vertices, &r.degenerate_faces, &r.inward_shells, &r.tiny_shells,
                     &r.topology.out_of_range_faces, &r.topology.repeated_index_faces, &r.topology.duplicate_faces,
                     &r.topology.unreferenced_vertices, &r.topology.boundary_edges, &r.topology.non_manifold_edges,
                     &r.topology.inconsistent_edges, &r.topology.non_manifold_vertices, &r.topology.t_junctions,
                     &r.self_intersections.intersecting_pairs, &r.self_intersections.near_folds,
                     &r.self_intersections.near_contacts})
    cut(*f);
  return r;
}

// check_mesh(mesh, c) from `full`, check_mesh(mesh, c') where c' differs from c in the
// degenerate thresholds only and kept every example: only the degenerate faces differ (they
// are tested on the same faces: valid indices, not a duplicate, finite vertices).
CheckReport with_degenerate_thresholds(CheckReport full, const TriangleMesh& m, const check::CheckParams& c) {
  const std::size_t nf = m.triangles.size();
  std::vector<std::uint8_t> measurable(nf, 0);
  for (std::size_t f = 0; f < nf; ++f) {
    const auto& t = m.triangles[f];
    measurable[f] = check::detail::face_is_valid(t, m.vertices.size()) && m.vertices[t[0]].allFinite() &&
                    m.vertices[t[1]].allFinite() && m.vertices[t[2]].allFinite();
  }
  for (const auto& l : full.topology.duplicate_faces.examples) measurable[l.faces[0]] = 0;
  Finding degenerate;
  for (std::size_t f = 0; f < nf; ++f) {
    if (!measurable[f]) continue;
    const auto& t = m.triangles[f];
    const auto &a = m.vertices[t[0]], &b = m.vertices[t[1]], &cc = m.vertices[t[2]];
    if (check::radius_ratio(a, b, cc) < c.degenerate_radius_ratio || check::triangle_area(a, b, cc) < c.degenerate_area_mm2 ||
        check::min_angle_deg(a, b, cc) < c.degenerate_min_angle_deg)
      degenerate.add(check::Location{{static_cast<int>(f), -1}, {-1, -1}, (a + b + cc) / 3.0}, c.max_examples);
  }
  full.degenerate_faces = std::move(degenerate);
  return truncated(std::move(full), c.max_examples);
}

class Repairer {
 public:
  // keep_handles: the rules of keep_topology() apply (the first run; a second runs without them).
  Repairer(const TriangleMesh& input, const RepairParams& p, bool keep_handles) : m_(input), p_(p), keep_handles_(keep_handles) {
    cp_ = p.check;
    cp_.tiny_shell_volume_mm3 = p.min_component_volume_mm3;
    cp_.tiny_shell_fraction = p.min_component_fraction;
    cp_.max_examples = std::numeric_limits<std::size_t>::max();
    cp_.self_intersections = true;
    cp_.degenerate_radius_ratio = std::max(cp_.degenerate_radius_ratio, p.min_radius_ratio);
    cp_.degenerate_min_angle_deg = std::max(cp_.degenerate_min_angle_deg, p.min_angle_deg);
    degenerate_rho_ = std::max(cp_.degenerate_radius_ratio, 1e-3);
    gate_ = check::GateParams::for_profile(p.profile);
    gate_.min_radius_ratio = gate_.min_radius_ratio_p5 = gate_.min_angle_deg = 0.0;  // not repaired
    origin_.resize(m_.vertices.size());
    std::iota(origin_.begin(), origin_.end(), 0);
    local_ = detail::LocalCheck(cp_);
    intersections_ = detail::LocalIntersections(cp_);
  }

  RepairReport& report() { return r_; }
  bool passed() const { return passed_; }                   // run() ended on a mesh that passes the gate
  // A rule of keep_topology() changed what was done, and either the gate still fails or the
  // intersections needed the rounds past those rules and handles were lost all the same.
  bool kept_handles_in_vain(const TriangleMesh& input) const {
    return kept_handles_ && (!passed_ || (past_rules_ && handles(m_) < handles(input)));
  }
  // Σ over components of (2 − χ − boundary loops) / 2: the genus of a closed surface, and of
  // one with holes (check::genus_sum() counts closed components only, and the input may be open).
  static int handles(const TriangleMesh& m) {
    const check::TopologyReport t = check::topology(m);
    int twice = 2 * static_cast<int>(t.component_info.size()) - static_cast<int>(t.holes.size());
    for (const auto& c : t.component_info) twice -= c.euler_characteristic;
    return twice / 2;
  }
  TriangleMesh& mesh() { return m_; }

  // input_report: check_mesh(input, cp_), which the first round would run (nullptr: it does).
  void run(const CheckReport* input_report = nullptr) {
    bool merged = false;
    const std::size_t max_rounds = 600;
    std::set<std::pair<int, int>> input_rim;
    bool first = true;
    TriangleMesh snapshot;
    std::vector<int> snapshot_origin;
    bool in_si = false;
    // The fixers before the self-intersection step never look at intersections, and most rounds
    // end in one of them (*measured* on LIDC2: 60 of 69). Such a round starts with the check
    // without the intersection test (a third of the check's time): when that already fails a
    // rule other than intersections, the full check would fail too and pick the same fixer.
    // That check is kept up to date locally (quick_check(), local_check.h: *measured* on headsq's
    // reconstruction, 209 of its 213 rounds start with it, and it was 62 % of the repair's
    // time). It leaves out the shells' rules (inward, tiny): where only they fail, the
    // fixers below find nothing to do but the one merge, which does not read the report, and
    // the round goes on to the full check as it would have.
    check::CheckParams cheap = cp_;
    cheap.self_intersections = false;
    const auto fix_before_intersections = [&](const CheckReport& rep) {
      if (fix_invalid(rep)) return true;
      if (!merged) {
        merged = true;
        if (merge_vertices()) return true;
      }
      return fix_duplicates(rep) || fix_fins(rep) || split_vertices(rep) || split_t_junctions(rep) ||
             fix_degenerate(rep);
    };
    for (; r_.rounds < max_rounds; ++r_.rounds) {
      if (!in_si && !first) {
        Stopwatch qw;
        const CheckReport quick = quick_check(cheap);
        r_.quick_check_seconds += qw.seconds();
        // Holes that a removal of degenerate faces opened are closed first, while their rims
        // are what the removal left (tubes_ knows them by their vertices).
        if (fill_pending_) {
          fill_pending_ = false;
          if (fill_holes(quick, input_rim)) continue;
        }
        const check::GateResult qg = check::apply_gate(quick, gate_);
        const bool fails_more = std::any_of(qg.violations.begin(), qg.violations.end(),
                                            [](const check::Violation& v) { return v.rule != "self_intersections"; });
        if (fails_more && fix_before_intersections(quick)) continue;
      }
      std::optional<CheckReport> own;
      if (!first || !input_report) {
        Stopwatch fw;
        own = full_check(cheap);
        r_.check_seconds += fw.seconds();
      } else {
        intersections_.store(m_, input_report->self_intersections);
      }
      const CheckReport& rep = own ? *own : *input_report;
      const check::GateResult g = check::apply_gate(rep, gate_);
      if (first) {
        for (const auto& l : rep.topology.boundary_edges.examples) input_rim.insert(key(l.vertices[0], l.vertices[1]));
        first = false;
      }
      if (in_si && !has_self_intersections(rep)) in_si = false;
      if (g.passed) {
        if (p_.shape_radius_ratio > 0 && shape_rounds_ < kShapeRounds) {
          ++shape_rounds_;
          if (improve_shapes()) continue;
        }
        passed_ = true;
        return;
      }
      if (fix_before_intersections(rep)) continue;
      if (has_self_intersections(rep) && p_.max_self_intersection_rounds > 0 && !si_given_up_) {
        if (!in_si && r_.self_intersection_rounds == 0) {
          snapshot = m_;
          snapshot_origin = origin_;
          si_removed_before_ = r_.self_intersecting_faces_removed;
        }
        // Holes from the last removal are filled first; a round only starts on a closed surface.
        if (fill_holes(rep, input_rim)) {
          in_si = true;
          continue;
        }
        if (static_cast<int>(r_.self_intersection_rounds) < p_.max_self_intersection_rounds) {
          remove_self_intersections(rep);
          in_si = true;
          continue;
        }
        // Out of rounds: undo them, and leave the intersections to the report.
        m_ = snapshot;
        local_.reset();
        intersections_.reset();
        origin_ = snapshot_origin;
        r_.self_intersections_unresolved = true;
        r_.self_intersecting_faces_removed = si_removed_before_;
        r_.holes_filled = holes_before_si_;
        r_.hole_faces_added = hole_faces_before_si_;
        r_.hole_vertices_added = hole_vertices_before_si_;
        r_.tubes_filled = tubes_before_si_;
        r_.branches_joined = branches_before_si_;
        tubes_.clear();
        branched_.clear();
        si_given_up_ = true;
        continue;
      }
      if (fill_holes(rep, input_rim)) continue;
      if (orient(rep)) continue;
      if (flip_inward(rep)) continue;
      if (remove_tiny(rep)) continue;
      local_pairs(rep, &r_.shell_intersections_left);
      return;  // nothing more can be fixed
    }
  }

  void finish() {
    // Drop unreferenced vertices, keeping the order of the others.
    std::vector<int> map(m_.vertices.size(), -1);
    for (const auto& t : m_.triangles)
      for (int v : t) map[v] = 0;
    int next = 0;
    std::vector<Eigen::Vector3d> kept;
    for (std::size_t v = 0; v < m_.vertices.size(); ++v)
      if (map[v] == 0) {
        map[v] = next++;
        kept.push_back(m_.vertices[v]);
      }
    r_.unreferenced_vertices_removed = m_.vertices.size() - kept.size();
    m_.vertices = std::move(kept);
    for (auto& t : m_.triangles)
      for (int& v : t) v = map[v];
  }

  check::GateParams gate_;
  check::CheckParams cp_;
  static constexpr int kShapeRounds = 6;  // rounds of improve_shapes() at most
  int shape_rounds_ = 0;
  double degenerate_rho_ = 1e-3;  // ρ below which the repair treats a face as degenerate (>= 1e-3)

 private:
  // Self-intersecting (and, if asked, nearly intersecting) pairs within one component: folds,
  // which a local re-meshing resolves. Pairs between two components (overlapping or touching
  // shells) need a boolean union, which this repair does not do: they are only reported.
  std::vector<std::array<int, 2>> local_pairs(const CheckReport& rep, std::size_t* between = nullptr) const {
    std::vector<std::array<int, 2>> out;
    const auto& comp = rep.topology.components.face_component;
    std::size_t other = 0;
    auto take = [&](const Finding& f) {
      for (const auto& l : f.examples) {
        if (l.faces[0] < 0 || l.faces[1] < 0) continue;
        if (comp[l.faces[0]] == comp[l.faces[1]])
          out.push_back(l.faces);
        else
          ++other;
      }
    };
    const auto& s = rep.self_intersections;
    take(s.intersecting_pairs);
    if (p_.resolve_near_self_intersections) {
      if (gate_.require_no_near_folds) take(s.near_folds);
      if (gate_.require_no_near_contacts) take(s.near_contacts);
    }
    if (between) *between = other;
    return out;
  }
  bool has_self_intersections(const CheckReport& rep) const { return !local_pairs(rep).empty(); }
  // In the first half of the self-intersection rounds a removal keeps the handles it can (its
  // rings do not take in a whole handle; a branched patch is closed as one); in the second half
  // the intersections are resolved at any cost.
  bool keep_topology() const {
    return keep_handles_ && static_cast<int>(r_.self_intersection_rounds) < p_.max_self_intersection_rounds / 2;
  }

  // Out-of-range or repeated indices, and faces on non-finite vertices.
  bool fix_invalid(const CheckReport& rep) {
    const auto& t = rep.topology;
    if (t.out_of_range_faces.count + t.repeated_index_faces.count + rep.non_finite_vertices.count == 0) return false;
    std::vector<std::uint8_t> dead(m_.triangles.size(), 0), bad_vertex(m_.vertices.size(), 0);
    for (int f : all_faces(t.out_of_range_faces)) dead[f] = 1;
    for (int f : all_faces(t.repeated_index_faces)) dead[f] = 1;
    for (const auto& l : rep.non_finite_vertices.examples) bad_vertex[l.vertices[0]] = 1;
    for (std::size_t f = 0; f < m_.triangles.size(); ++f)
      if (!dead[f])
        for (int v : m_.triangles[f]) dead[f] = dead[f] || bad_vertex[v];
    const std::size_t n = remove(dead);
    r_.invalid_faces_removed += n;
    return n > 0;  // a non-finite vertex no face uses any more is dropped at the end
  }

  // Single-linkage clustering of vertices within the tolerance over a hash grid of that cell
  // size; every cluster maps to its lowest vertex.
  bool merge_vertices() {
    const int nv = static_cast<int>(m_.vertices.size());
    check::detail::UnionFind uf(nv);
    const double tol = p_.merge_tolerance_mm;
    if (tol == 0.0) {
      const auto canon = check::detail::canonical_vertices(m_);
      for (int v = 0; v < nv; ++v) uf.unite(v, canon[v]);
    } else {
      struct CellHash {
        std::size_t operator()(const std::array<long long, 3>& c) const {
          return static_cast<std::size_t>(c[0] * 73856093LL ^ c[1] * 19349663LL ^ c[2] * 83492791LL);
        }
      };
      std::unordered_map<std::array<long long, 3>, std::vector<int>, CellHash> grid;
      auto cell = [tol](const Eigen::Vector3d& p) {
        return std::array<long long, 3>{static_cast<long long>(std::floor(p.x() / tol)),
                                        static_cast<long long>(std::floor(p.y() / tol)),
                                        static_cast<long long>(std::floor(p.z() / tol))};
      };
      for (int v = 0; v < nv; ++v)
        if (m_.vertices[v].allFinite()) grid[cell(m_.vertices[v])].push_back(v);
      for (int v = 0; v < nv; ++v) {
        if (!m_.vertices[v].allFinite()) continue;
        const auto c = cell(m_.vertices[v]);
        for (long long dx = -1; dx <= 1; ++dx)
          for (long long dy = -1; dy <= 1; ++dy)
            for (long long dz = -1; dz <= 1; ++dz) {
              auto it = grid.find({c[0] + dx, c[1] + dy, c[2] + dz});
              if (it == grid.end()) continue;
              for (int w : it->second)
                if (w > v && (m_.vertices[w] - m_.vertices[v]).norm() <= tol) uf.unite(v, w);
            }
      }
    }
    // Representative = lowest index of the cluster.
    std::vector<int> lowest(nv, -1);
    for (int v = 0; v < nv; ++v) {
      const int root = uf.find(v);
      if (lowest[root] < 0) lowest[root] = v;
    }
    std::size_t merged = 0;
    std::vector<std::uint8_t> used(nv, 0);
    for (const auto& t : m_.triangles)
      for (int v : t) used[v] = 1;
    std::vector<int> map(nv);
    for (int v = 0; v < nv; ++v) {
      map[v] = lowest[uf.find(v)];
      if (map[v] != v && used[v]) ++merged;
    }
    if (merged == 0) return false;
    for (auto& t : m_.triangles)
      for (int& v : t) v = map[v];
    r_.vertices_merged += merged;
    return true;
  }

  bool fix_duplicates(const CheckReport& rep) {
    if (rep.topology.duplicate_faces.count == 0) return false;
    std::vector<std::uint8_t> dead(m_.triangles.size(), 0);
    for (int f : all_faces(rep.topology.duplicate_faces)) dead[f] = 1;
    r_.duplicate_faces_removed += remove(dead);
    return true;
  }

  // Non-manifold edges: remove the faces on the edge that have a boundary edge (dangling fins);
  // if more than two faces remain, remove all of them (the hole is filled later).
  bool fix_fins(const CheckReport& rep) {
    if (rep.topology.non_manifold_edges.count == 0) return false;
    std::unordered_map<std::pair<int, int>, int, EdgeHash> rim;
    for (const auto& l : rep.topology.boundary_edges.examples) rim[key(l.vertices[0], l.vertices[1])] = 1;
    const VertexFaces vf(m_);
    std::vector<std::uint8_t> dead(m_.triangles.size(), 0);
    for (const auto& l : rep.topology.non_manifold_edges.examples) {
      const int a = l.vertices[0], b = l.vertices[1];
      std::vector<int> on_edge, dangling;
      vf.each(a, [&](int f) {
        if (!has(m_.triangles[f], b)) return;
        on_edge.push_back(f);
        const auto& t = m_.triangles[f];
        for (int k = 0; k < 3; ++k)
          if (rim.count(key(t[k], t[(k + 1) % 3]))) {
            dangling.push_back(f);
            break;
          }
      });
      if (on_edge.size() - dangling.size() <= 2) {
        for (int f : dangling) dead[f] = 1;
      } else {
        for (int f : on_edge) dead[f] = 1;
      }
    }
    const std::size_t n = remove(dead);
    r_.fin_faces_removed += n;
    return n > 0;
  }

  // One vertex per fan: the fan with the lowest face keeps the vertex, the others get copies.
  bool split_vertices(const CheckReport& rep) {
    if (rep.topology.non_manifold_vertices.count == 0) return false;
    const VertexFaces vf(m_);
    std::size_t added = 0;
    for (const auto& l : rep.topology.non_manifold_vertices.examples) {
      const int v = l.vertices[0];
      std::vector<int> fs;
      vf.each(v, [&](int f) { fs.push_back(f); });
      std::sort(fs.begin(), fs.end());
      check::detail::UnionFind uf(static_cast<int>(fs.size()));
      for (std::size_t i = 0; i < fs.size(); ++i)
        for (std::size_t j = i + 1; j < fs.size(); ++j) {
          const auto &s = m_.triangles[fs[i]], &t = m_.triangles[fs[j]];
          for (int w : s)
            if (w != v && has(t, w)) uf.unite(static_cast<int>(i), static_cast<int>(j));
        }
      std::vector<int> label;
      const int fans = uf.labels(label);
      for (int fan = 1; fan < fans; ++fan) {
        const int copy = static_cast<int>(m_.vertices.size());
        m_.vertices.push_back(m_.vertices[v]);
        origin_.push_back(origin_[v]);
        for (std::size_t i = 0; i < fs.size(); ++i)
          if (label[i] == fan)
            for (int& x : m_.triangles[fs[i]])
              if (x == v) x = copy;
        ++added;
      }
    }
    r_.vertices_split += added;
    return added > 0;
  }

  // A T-junction vertex v inside the edge a → b of face (a, b, c): split into (a, v, c), (v, b, c).
  bool split_t_junctions(const CheckReport& rep) {
    if (rep.topology.t_junctions.count == 0) return false;
    std::vector<std::uint8_t> touched(m_.triangles.size(), 0);
    std::size_t n = 0;
    for (const auto& l : rep.topology.t_junctions.examples) {
      const int f = l.faces[0], v = l.vertices[0], a = l.vertices[1];
      if (f < 0 || touched[f]) continue;
      const auto t = m_.triangles[f];
      const int i = t[0] == a ? 0 : (t[1] == a ? 1 : (t[2] == a ? 2 : -1));
      if (i < 0) continue;
      const int b = t[(i + 1) % 3], c = t[(i + 2) % 3];
      touched[f] = 1;
      m_.triangles[f] = {a, v, c};
      m_.triangles.push_back({v, b, c});
      touched.push_back(1);
      ++n;
    }
    r_.t_junctions_split += n;
    return n > 0;
  }

  // Needles (a side below 1/10 of the longest): collapse the shortest side. Caps (an angle near
  // 180°): flip the longest side when the face across it makes two better triangles that turn the
  // same way (the new edge must not exist yet); otherwise collapse the cap's shortest side when it
  // is short against the mesh (below the median edge length). A collapse is done only when it
  // keeps the topology (the link condition) and turns no face over (try_collapse). Otherwise one
  // of the face's vertices moves along the surface to where its faces have the best shapes
  // (try_relocate). Otherwise a cap's longest side is split at a new vertex (split_cap). A
  // collapse, flip, move or split that makes an intersection is undone at the end of the round
  // (undo_intersecting_moves). Only when none of these applies is the face removed with every
  // face around its vertices; the hole is refilled next round, as a tube where the removal
  // wrapped round a handle (prepare_removal).
  // A collapse without the link condition pinches a handle that the smooth surface narrowed to
  // an edge's length: 6 of the first 7 collapses on headsq did, and a cascade of duplicate, fin
  // and tiny-shell removals cost 3 of its 103 handles (*measured*). Such forced collapses were
  // the last resort here until the cap split and the tubes: they cost TotalSegmentator 3 of its
  // 228 handles and headsq 0–2 of 103 over cover seeds 0–9 (*measured*; now 0 and 0). A removal
  // of a cap whose rim is nearly straight is refilled by another cap, so removal alone can loop
  // (*measured* on LIDC2 with edge neighbours only: 200 rounds, 1,744 faces removed and refilled,
  // 104 caps still there): the vertex stars go, which leaves a rounder hole, and past a budget of
  // removals the forced collapse comes back.
  // A fix locks the vertices it moved and their neighbours for the rest of the round, so that
  // each test sees the mesh that its fix changes.
  bool fix_degenerate(const CheckReport& rep) {
    if (rep.degenerate_faces.count == 0) return false;
    return fix_bad_faces(all_faces(rep.degenerate_faces), true);
  }

  // The shape pass (RepairParams::shape_radius_ratio): the faces below it get the fixes of
  // fix_bad_faces() that keep the topology, never a removal.
  bool improve_shapes() {
    const std::vector<int> faces = faces_below_radius_ratio(m_, p_.shape_radius_ratio);
    return !faces.empty() && fix_bad_faces(faces, false);
  }

  // may_remove: where no flip, collapse, move or split applies, the face goes (with its vertices'
  // stars, refilled next round); else it is left.
  bool fix_bad_faces(const std::vector<int>& faces, bool may_remove) {
    const VertexFaces vf(m_);
    std::vector<int> map(m_.vertices.size());
    std::iota(map.begin(), map.end(), 0);
    std::vector<std::uint8_t> locked(m_.vertices.size(), 0), dead(m_.triangles.size(), 0);
    const double median_edge = median_edge_length();
    std::size_t collapsed = 0, flipped = 0, relocated = 0, split = 0;
    std::size_t removed_now = 0;  // faces marked for removal in this round
    for (int f : faces) {
      const auto t = m_.triangles[f];
      if (locked[t[0]] || locked[t[1]] || locked[t[2]] || dead[f]) continue;
      double len[3];
      for (int k = 0; k < 3; ++k) len[k] = (m_.vertices[t[(k + 1) % 3]] - m_.vertices[t[k]]).norm();
      const int s = static_cast<int>(std::min_element(len, len + 3) - len);
      const int l = static_cast<int>(std::max_element(len, len + 3) - len);
      const double longest = len[l];
      const bool needle = len[s] < 0.1 * longest || longest == 0.0;
      const bool short_side = needle || len[s] < median_edge;  // worth collapsing
      if (!needle && flip_cap(f, l, vf, locked)) {
        ++flipped;
        continue;
      }
      if (short_side && try_collapse(t[s], t[(s + 1) % 3], vf, locked, map)) {
        ++collapsed;
        continue;
      }
      if (const std::size_t moved = try_relocate(f, vf, locked)) {
        relocated += moved;
        continue;
      }
      bool deferred = false;
      if (may_remove && !needle && split_cap(f, l, vf, locked, map, dead, &deferred)) {
        ++split;
        continue;
      }
      if (deferred || !may_remove) continue;
      // When none of the fixes above applies, the face goes with every face around its three
      // vertices, and the hole is refilled next round (as a tube where the faces removed
      // wrapped round a handle: prepare_removal()). Once such removals have taken 2 % of the
      // input's faces, the old fixes instead, which always end: the short side is collapsed
      // even where that changes the topology, else the face goes with its edge neighbours.
      // (A refill can make bad faces again: on a torus whose tube has three vertices round it,
      // removals and refills without a bound took every face.)
      const bool fresh = static_cast<double>(r_.degenerate_faces_removed + removed_now) <
                         kRemovalBudget * static_cast<double>(r_.input_faces);
      if (!fresh && short_side) {
        const int a = t[s], b = t[(s + 1) % 3];
        if (a != b && !locked[a] && !locked[b]) {
          merge(a, b, m_.vertices[std::min(a, b)], vf, locked, map);
          ++collapsed;
          continue;
        }
      }
      const auto kill = [&](int g) {
        removed_now += !dead[g];
        dead[g] = 1;
      };
      kill(f);
      for (int k = 0; k < 3; ++k)
        vf.each(t[k], [&](int g) {
          if (fresh || has(m_.triangles[g], t[(k + 1) % 3])) kill(g);
        });
      for (int k = 0; k < 3; ++k) lock_ring(t[k], vf, locked);
    }
    const std::size_t undone = undo_intersecting_moves(vf, map, collapsed, flipped, relocated, split);
    r_.degenerate_edges_split += split;
    r_.degenerate_edges_collapsed += collapsed;
    r_.degenerate_edges_flipped += flipped;
    r_.degenerate_vertices_moved += relocated;
    if (removed_now > 0) prepare_removal(dead, vf);
    const std::size_t removed = remove(dead);
    fill_pending_ = fill_pending_ || removed > 0;
    r_.degenerate_faces_removed += removed;
    // An undone fix is progress too: the next round tries a shorter move, or something else.
    return collapsed + flipped + relocated + split + removed + undone > 0;
  }

  // The vertices that share a face with v (sorted, without v); *boundary: an edge of v has one face.
  void ring_of(int v, const VertexFaces& vf, std::vector<int>& out, bool* boundary = nullptr) const {
    out.clear();
    vf.each(v, [&](int f) {
      for (int w : m_.triangles[f])
        if (w != v) out.push_back(w);
    });
    std::sort(out.begin(), out.end());
    if (boundary) {  // on a manifold every edge of v appears twice, once per face
      *boundary = false;
      for (std::size_t i = 0; i < out.size();) {
        std::size_t j = i;
        while (j < out.size() && out[j] == out[i]) ++j;
        *boundary = *boundary || j - i == 1;
        i = j;
      }
    }
    out.erase(std::unique(out.begin(), out.end()), out.end());
  }

  void lock_ring(int v, const VertexFaces& vf, std::vector<std::uint8_t>& locked) const {
    locked[v] = 1;
    vf.each(v, [&](int f) {
      for (int w : m_.triangles[f]) locked[w] = 1;
    });
  }

  // Shape of a triangle against the thresholds that make a face degenerate here: the smaller of
  // ρ / degenerate ρ and (when set) smallest angle / degenerate angle; below 1 is degenerate.
  double shape(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) const {
    double q = check::radius_ratio(a, b, c) / degenerate_rho_;
    if (cp_.degenerate_min_angle_deg > 0) q = std::min(q, check::min_angle_deg(a, b, c) / cp_.degenerate_min_angle_deg);
    return q;
  }

  // Calls visit(face, shape now, shape with v at p) for v's faces, other than those containing
  // `skip`; returns false (and stops) when one of them turns over (its normal against the current one).
  template <class Visit>
  bool each_moved_face(int v, const Eigen::Vector3d& p, const VertexFaces& vf, int skip, Visit&& visit) const {
    const auto& P = m_.vertices;
    bool ok = true;
    vf.each(v, [&](int f) {
      const auto& t = m_.triangles[f];
      if (!ok || (skip >= 0 && has(t, skip))) return;
      Eigen::Vector3d x[3], y[3];
      for (int k = 0; k < 3; ++k) {
        x[k] = P[t[k]];
        y[k] = t[k] == v ? p : P[t[k]];
      }
      const Eigen::Vector3d n0 = (x[1] - x[0]).cross(x[2] - x[0]), n1 = (y[1] - y[0]).cross(y[2] - y[0]);
      if (!(n1.dot(n0) > 0)) {
        ok = false;
        return;
      }
      visit(f, shape(x[0], x[1], x[2]), shape(y[0], y[1], y[2]));
    });
    return ok;
  }

  // Collapses edge a–b (the higher index into the lower) when that keeps the topology and the
  // orientation: the common neighbours of a and b are exactly the apexes of the faces on the edge
  // (the link condition of Dey et al. 1999; an interior edge between two boundary vertices fails
  // it too), and no remaining face around a or b turns over. The merged vertex goes to a, to b
  // or to their midpoint, whichever leaves the best worst face (ties: that order).
  bool try_collapse(int a, int b, const VertexFaces& vf, std::vector<std::uint8_t>& locked, std::vector<int>& map) {
    if (a == b || locked[a] || locked[b] || banned_collapses_.count(key(a, b))) return false;
    std::vector<int> ra, rb, common, apex;
    bool a_boundary = false, b_boundary = false;
    ring_of(a, vf, ra, &a_boundary);
    ring_of(b, vf, rb, &b_boundary);
    std::set_intersection(ra.begin(), ra.end(), rb.begin(), rb.end(), std::back_inserter(common));
    vf.each(a, [&](int f) {
      if (!has(m_.triangles[f], b)) return;
      for (int w : m_.triangles[f])
        if (w != a && w != b) apex.push_back(w);
    });
    std::sort(apex.begin(), apex.end());
    if (apex.empty() || apex.size() > 2 || common != apex) return false;
    if (apex.size() == 2 && a_boundary && b_boundary) return false;
    if (ra.size() + rb.size() - common.size() <= 4) return false;  // a tetrahedron would fold flat
    const auto& P = m_.vertices;
    const Eigen::Vector3d candidates[3] = {P[a], P[b], 0.5 * (P[a] + P[b])};
    double best = 0.0;
    int pick = -1;
    for (int c = 0; c < 3; ++c) {
      double q = std::numeric_limits<double>::infinity();
      const auto worst = [&q](int, double, double after) { q = std::min(q, after); };
      if (!each_moved_face(a, candidates[c], vf, b, worst) || !each_moved_face(b, candidates[c], vf, a, worst)) continue;
      if (q > best) {
        best = q;
        pick = c;
      }
    }
    if (pick < 0 || best * degenerate_rho_ < 1e-3) return false;  // a new face would be degenerate by ρ
    Move mv;
    mv.v = std::min(a, b);
    mv.old_position = P[mv.v];
    mv.gone = std::max(a, b);
    moves_.push_back(mv);
    merge(a, b, candidates[pick], vf, locked, map);
    return true;
  }

  // Merges the higher of a, b into the lower (applied to the faces at the end of the round),
  // which moves to p; locks both rings.
  void merge(int a, int b, const Eigen::Vector3d& p, const VertexFaces& vf, std::vector<std::uint8_t>& locked,
             std::vector<int>& map) {
    m_.vertices[std::min(a, b)] = p;
    map[std::max(a, b)] = std::min(a, b);
    lock_ring(a, vf, locked);
    lock_ring(b, vf, locked);
  }

  // Applies this round's collapses (`map`), then undoes the collapses and moves that made a face
  // intersect another, and subtracts them from the counts. An undone collapse is not tried again;
  // an undone move's vertex gets half the reach next time and no move after kMoveTries. A move in
  // the tangent plane, or a collapse, can push a face through a nearby sheet (a handle narrowed
  // to an edge's length, *measured* on headsq: 32 intersecting pairs, whose removal and
  // refilling cost two handles).
  std::size_t undo_intersecting_moves(const VertexFaces& vf, std::vector<int>& map, std::size_t& collapsed,
                                      std::size_t& flipped, std::size_t& relocated, std::size_t& split) {
    std::vector<std::array<int, 3>> before = m_.triangles;
    const auto apply_map = [&] {
      m_.triangles = before;
      for (auto& t : m_.triangles)
        for (int& v : t) v = map[v];
    };
    apply_map();
    if (moves_.empty()) return 0;
    std::vector<std::uint8_t> changed(m_.triangles.size(), 0);
    const auto faces_of = [&](const Move& mv, auto&& visit) {
      if (mv.v >= 0) vf.each(mv.v, visit);
      if (mv.gone >= 0) vf.each(mv.gone, visit);
      for (int f : mv.faces)
        if (f >= 0) visit(f);
      for (int f : mv.added)
        if (f >= 0) visit(f);
    };
    for (const auto& mv : moves_) faces_of(mv, [&](int f) { changed[f] = 1; });
    std::vector<std::uint8_t> hit(m_.triangles.size(), 0);
    // The near self-intersections that the repair resolves count too (local_pairs()).
    check::SelfIntersectionParams near;
    const bool folds = p_.resolve_near_self_intersections && gate_.require_no_near_folds;
    const bool contacts = p_.resolve_near_self_intersections && gate_.require_no_near_contacts;
    near.near_fold_deg = folds ? cp_.near_fold_deg : 0.0;
    near.near_contact_mm = contacts ? cp_.near_contact_mm : 0.0;
    near.near_contact_rel = contacts ? cp_.near_contact_rel : 0.0;
    const auto new_pairs = check::intersecting_pairs_near_local(m_, changed, near);
    if (new_pairs.empty()) {
      moves_.clear();
      return 0;
    }
    // Only pairs the fixes made count: the same test on the mesh as it was before them.
    TriangleMesh old_mesh;
    old_mesh.vertices = m_.vertices;
    old_mesh.triangles = before;
    for (const auto& mv : moves_) {
      if (mv.v >= 0) old_mesh.vertices[mv.v] = mv.old_position;
      for (int k = 0; k < 2; ++k) {
        if (mv.faces[k] >= 0) old_mesh.triangles[mv.faces[k]] = mv.old_faces[k];
        if (mv.added[k] >= 0) old_mesh.triangles[mv.added[k]] = mv.no_face();
      }
    }
    const auto old_pairs = check::intersecting_pairs_near_local(old_mesh, changed, near);
    for (const auto& pr : new_pairs)
      if (!std::binary_search(old_pairs.begin(), old_pairs.end(), pr)) hit[pr[0]] = hit[pr[1]] = 1;
    bool remap = false;
    std::size_t undone = 0;
    for (const auto& mv : moves_) {
      bool bad = false;
      faces_of(mv, [&](int f) { bad = bad || hit[f]; });
      if (!bad) continue;
      ++undone;
      if (mv.added[0] >= 0) {  // a split: the old pair back, the new faces invalid (removed next round)
        for (int k = 0; k < 2; ++k) {
          before[mv.faces[k]] = mv.old_faces[k];
          before[mv.added[k]] = mv.no_face();
        }
        banned_splits_.insert(mv.edge);
        remap = true;
        --split;
        continue;
      }
      if (mv.faces[0] >= 0) {
        for (int k = 0; k < 2; ++k) before[mv.faces[k]] = mv.old_faces[k];
        banned_flips_.insert(mv.edge);
        remap = true;
        --flipped;
        continue;
      }
      m_.vertices[mv.v] = mv.old_position;
      if (mv.gone >= 0) {
        map[mv.gone] = mv.gone;
        banned_collapses_.insert(key(mv.v, mv.gone));
        remap = true;
        --collapsed;
      } else {
        if (undone_moves_.size() < m_.vertices.size()) undone_moves_.resize(m_.vertices.size(), 0);
        ++undone_moves_[mv.v];
        --relocated;
      }
    }
    if (remap) apply_map();
    moves_.clear();
    return undone;
  }

  // The shapes of v's faces with v at p, each capped at 1 (non-degenerate is good enough), in
  // ascending order; empty when one of them turns over.
  std::vector<double> ring_shapes(int v, const Eigen::Vector3d& p, const VertexFaces& vf) const {
    std::vector<double> out;
    const bool ok = each_moved_face(v, p, vf, -1, [&](int, double, double q) { out.push_back(std::min(q, 1.0)); });
    if (!ok) return {};
    std::sort(out.begin(), out.end());
    return out;
  }

  // Whether shapes `a` are better than `b` (leximin: the worst face first, then the next): the
  // first difference is a gain of at least `margin`.
  // Empty means a face turned over (or has no area now): anything else is better.
  static bool leximin_better(const std::vector<double>& a, const std::vector<double>& b, double margin) {
    if (a.empty()) return false;
    if (b.empty()) return true;
    for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i)
      if (a[i] != b[i]) return a[i] >= b[i] + margin;
    return false;
  }

  // Compass search in the plane through `at` normal to n for the point whose shapes (shapes_at:
  // sorted, empty when a face turns over) are best by leximin_better(): steps from a quarter of
  // `scale` down to a hundredth, at most `reach` from where it starts. Updates at and cur
  // (cur: shapes_at(at) on entry).
  template <class ShapesAt>
  static void compass_search(const Eigen::Vector3d& n, double scale, double reach, Eigen::Vector3d& at,
                             std::vector<double>& cur, ShapesAt&& shapes_at) {
    const Eigen::Vector3d e1 = n.unitOrthogonal(), e2 = n.cross(e1), start = at;
    for (double h = 0.25 * scale; h > 0.01 * scale; h *= 0.5) {
      bool improved = true;
      for (int iter = 0; improved && iter < 8; ++iter) {
        improved = false;
        for (int k = 0; k < 8; ++k) {
          const double a = k * (M_PI / 4);
          const Eigen::Vector3d p = at + h * (std::cos(a) * e1 + std::sin(a) * e2);
          if ((p - start).norm() > reach) continue;
          std::vector<double> q = shapes_at(p);
          if (leximin_better(q, cur, 1e-4)) {
            cur = std::move(q);
            at = p;
            improved = true;
          }
        }
      }
    }
  }

  // Moves the vertices of face f along the surface, one after the other, each to where its faces
  // have the best shapes (leximin, see shape()): a compass search in the vertex's tangent plane
  // (the area-weighted normal of its faces), within half its mean edge length of where it was
  // (halved for each of its undone moves),
  // that turns no face over. A move is kept when it raises the leximin by at least 1 % of the
  // degenerate threshold. Boundary vertices stay. Returns how many vertices moved.
  std::size_t try_relocate(int f, const VertexFaces& vf, std::vector<std::uint8_t>& locked) {
    const auto t = m_.triangles[f];
    auto& P = m_.vertices;
    std::vector<int> ring;
    std::size_t moved = 0;
    for (int v : t) {
      const int tries = static_cast<std::size_t>(v) < undone_moves_.size() ? undone_moves_[v] : 0;
      if (locked[v] || tries >= kMoveTries) continue;
      bool boundary = false;
      ring_of(v, vf, ring, &boundary);
      if (boundary || ring.size() < 3) continue;
      Eigen::Vector3d n = Eigen::Vector3d::Zero();
      vf.each(v, [&](int g) {
        const auto& u = m_.triangles[g];
        n += (P[u[1]] - P[u[0]]).cross(P[u[2]] - P[u[0]]);
      });
      if (!(n.norm() > 0)) continue;
      n.normalize();
      double mean_edge = 0.0;
      for (int w : ring) mean_edge += (P[w] - P[v]).norm();
      mean_edge /= static_cast<double>(ring.size());
      const Eigen::Vector3d start = P[v];
      const std::vector<double> initial = ring_shapes(v, start, vf);
      Eigen::Vector3d at = start;
      std::vector<double> cur = initial;
      compass_search(n, mean_edge, 0.5 * mean_edge / (1 << tries), at, cur,
                     [&](const Eigen::Vector3d& p) { return ring_shapes(v, p, vf); });
      if (!leximin_better(cur, initial, 0.01)) continue;
      Move mv;
      mv.v = v;
      mv.old_position = start;
      moves_.push_back(mv);
      P[v] = at;
      ++moved;
    }
    if (moved > 0)
      for (int v : t) lock_ring(v, vf, locked);
    return moved;
  }

  double median_edge_length() const {
    std::vector<double> e;
    e.reserve(m_.triangles.size());
    for (const auto& t : m_.triangles) e.push_back((m_.vertices[t[1]] - m_.vertices[t[0]]).norm());
    return median(std::move(e));
  }

  // Side l (t[l] → t[l+1]) of face f = (a, b, c) with the one face across it, g = (b, a, d).
  struct EdgePair {
    int f = -1, g = -1, a = -1, b = -1, c = -1, d = -1;
  };
  // Finds it; false when the edge is not manifold (one face, or more than two) or c = d.
  bool edge_pair(int f, int l, const VertexFaces& vf, EdgePair& e) const {
    const auto& t = m_.triangles[f];
    e.f = f;
    e.a = t[l];
    e.b = t[(l + 1) % 3];
    e.c = t[(l + 2) % 3];
    e.g = e.d = -1;
    int count = 0;
    vf.each(e.a, [&](int h) {
      if (h != f && has(m_.triangles[h], e.b)) {
        e.g = h;
        ++count;
      }
    });
    if (count != 1) return false;
    const auto& u = m_.triangles[e.g];
    for (int k = 0; k < 3; ++k)
      if (u[k] == e.b && u[(k + 1) % 3] == e.a) e.d = u[(k + 2) % 3];
    return e.d >= 0 && e.d != e.c;
  }

  // Flips side l (t[l] → t[l+1]) of face f with the one face across it: f = (a, b, c) and
  // g = (b, a, d) become (a, d, c) and (d, b, c). Done only when the edge is manifold, c ≠ d,
  // the edge c–d does not exist, neither new face turns against the old pair's normal, the
  // worse new face is better than the worse old one, and no vertex is locked.
  bool flip_cap(int f, int l, const VertexFaces& vf, std::vector<std::uint8_t>& locked) {
    EdgePair e;
    if (!edge_pair(f, l, vf, e)) return false;
    const int a = e.a, b = e.b, c = e.c, d = e.d, g = e.g;
    if (locked[d] || banned_flips_.count(key(a, b))) return false;
    bool exists = false;
    vf.each(c, [&](int h) { exists = exists || has(m_.triangles[h], d); });
    if (exists) return false;
    const auto& P = m_.vertices;
    auto normal = [&](int x, int y, int z) { return (P[y] - P[x]).cross(P[z] - P[x]); };
    auto rho = [&](int x, int y, int z) { return check::radius_ratio(P[x], P[y], P[z]); };
    const Eigen::Vector3d n_old = normal(a, b, c) + normal(b, a, d);
    if (!(normal(a, d, c).dot(n_old) > 0 && normal(d, b, c).dot(n_old) > 0)) return false;
    const double before = std::min(rho(a, b, c), rho(b, a, d));
    const double after = std::min(rho(a, d, c), rho(d, b, c));
    if (!(after > before) || after < 1e-3) return false;
    Move mv;
    mv.faces[0] = f;
    mv.faces[1] = g;
    mv.old_faces[0] = m_.triangles[f];
    mv.old_faces[1] = m_.triangles[g];
    mv.edge = key(a, b);
    moves_.push_back(mv);
    m_.triangles[f] = {a, d, c};
    m_.triangles[g] = {d, b, c};
    locked[a] = locked[b] = locked[c] = locked[d] = 1;
    return true;
  }

  // Splits the edge a–b of pair e at a new vertex v at p: (a, v, c), (v, b, c), (b, v, d),
  // (v, a, d). The two new faces are appended (dead and map grow with them); the four vertices'
  // rings are locked; the split is undone at the end of the round if it made an intersection.
  void split_edge(const EdgePair& e, const Eigen::Vector3d& p, const VertexFaces& vf, std::vector<std::uint8_t>& locked,
                  std::vector<int>& map, std::vector<std::uint8_t>& dead) {
    const int v = static_cast<int>(m_.vertices.size());
    m_.vertices.push_back(p);
    map.push_back(v);
    locked.push_back(1);
    Move mv;
    mv.faces[0] = e.f;
    mv.faces[1] = e.g;
    mv.old_faces[0] = m_.triangles[e.f];
    mv.old_faces[1] = m_.triangles[e.g];
    mv.edge = key(e.a, e.b);
    mv.added[0] = static_cast<int>(m_.triangles.size());
    mv.added[1] = mv.added[0] + 1;
    moves_.push_back(mv);
    m_.triangles[e.f] = {e.a, v, e.c};
    m_.triangles[e.g] = {e.b, v, e.d};
    m_.triangles.push_back({v, e.b, e.c});
    m_.triangles.push_back({v, e.a, e.d});
    dead.resize(m_.triangles.size(), 0);
    for (int w : {e.a, e.b, e.c, e.d}) lock_ring(w, vf, locked);
  }

  // Splits side l of cap f (its longest) and the face across it at a new vertex placed where the
  // four new faces have the best shapes (leximin; a compass search in the pair's mean plane
  // within half the side's length of its midpoint).
  // The fix for a cap where the flip would make an edge c–d that exists (a handle narrowed to an
  // edge's width) and the collapse would break the link condition: it keeps the topology. Done
  // only when the edge is manifold, c ≠ d, no vertex is locked, no new face turns against its
  // old face, and the worst new face is better than the worse old one (or good). *deferred: only
  // a lock (a fix of this round next to it) stopped it, so the next round may do it.
  bool split_cap(int f, int l, const VertexFaces& vf, std::vector<std::uint8_t>& locked, std::vector<int>& map,
                 std::vector<std::uint8_t>& dead, bool* deferred) {
    *deferred = false;
    EdgePair e;
    if (!edge_pair(f, l, vf, e)) return false;
    const int a = e.a, b = e.b, c = e.c, d = e.d;
    if (banned_splits_.count(key(a, b))) return false;
    if (locked[a] || locked[b] || locked[c] || locked[d]) {
      *deferred = true;
      return false;
    }
    const auto& P = m_.vertices;
    const Eigen::Vector3d nf = (P[b] - P[a]).cross(P[c] - P[a]), ng = (P[a] - P[b]).cross(P[d] - P[b]);
    const Eigen::Vector3d n = nf.normalized() + ng.normalized();
    if (!(n.norm() > 0)) return false;
    const std::array<std::array<int, 3>, 4> faces = {{{a, -1, c}, {-1, b, c}, {b, -1, d}, {-1, a, d}}};
    const auto shapes_at = [&](const Eigen::Vector3d& p) {
      std::vector<double> out;
      for (int i = 0; i < 4; ++i) {
        Eigen::Vector3d x[3];
        for (int k = 0; k < 3; ++k) x[k] = faces[i][k] < 0 ? p : P[faces[i][k]];
        if (!((x[1] - x[0]).cross(x[2] - x[0]).dot(i < 2 ? nf : ng) > 0)) return std::vector<double>{};
        out.push_back(std::min(shape(x[0], x[1], x[2]), 1.0));
      }
      std::sort(out.begin(), out.end());
      return out;
    };
    std::vector<double> old_shapes = {std::min(shape(P[a], P[b], P[c]), 1.0), std::min(shape(P[b], P[a], P[d]), 1.0)};
    std::sort(old_shapes.begin(), old_shapes.end());
    const double side = (P[b] - P[a]).norm();
    Eigen::Vector3d at = 0.5 * (P[a] + P[b]);
    std::vector<double> cur = shapes_at(at);
    compass_search(n.normalized(), side, 0.5 * side, at, cur, shapes_at);
    if (cur.empty() || !(cur[0] >= std::min(1.0, old_shapes[0] + 0.01))) return false;
    split_edge(e, at, vf, locked, map, dead);
    return true;
  }

  // Faces of intersecting (and, if asked, nearly intersecting) pairs plus a vertex-ring
  // neighbourhood that grows with every round.
  void remove_self_intersections(const CheckReport& rep) {
    if (r_.self_intersection_rounds == 0) {
      holes_before_si_ = r_.holes_filled;
      hole_faces_before_si_ = r_.hole_faces_added;
      hole_vertices_before_si_ = r_.hole_vertices_added;
      tubes_before_si_ = r_.tubes_filled;
      branches_before_si_ = r_.branches_joined;
    }
    if (keep_handles_ && kept_handles_ && !keep_topology()) past_rules_ = true;
    std::vector<std::uint8_t> dead(m_.triangles.size(), 0);
    for (const auto& pair : local_pairs(rep)) dead[pair[0]] = dead[pair[1]] = 1;
    const int rings = p_.neighbourhood_rings + static_cast<int>(r_.self_intersection_rounds);
    const VertexFaces vf(m_);
    for (int ring = 0; ring < rings; ++ring) {
      std::vector<std::uint8_t> ring_vertex(m_.vertices.size(), 0), grown = dead;
      for (std::size_t f = 0; f < m_.triangles.size(); ++f)
        if (dead[f])
          for (int v : m_.triangles[f]) ring_vertex[v] = 1;
      for (std::size_t v = 0; v < m_.vertices.size(); ++v)
        if (ring_vertex[v]) vf.each(static_cast<int>(v), [&](int g) { grown[g] = 1; });
      // A ring that would take in a whole handle (a thin tunnel next to the fold) is not added
      // there in the first half of the rounds: the refill could not give it back. In the second
      // half the rings grow regardless (where the fold is entangled with the tunnel, the small
      // removal's refill crosses again, round after round: *measured* on LIDC2 at seed 2, where
      // the rounds ran out and the gate failed when the rule held in every round).
      if (!keep_topology()) {
        dead = std::move(grown);
        continue;
      }
      const Patch pt = patch_of(grown);
      for (std::size_t i = 0; i < pt.faces.size(); ++i)
        if (pt.handles[pt.topo.components.face_component[i]] > 0 && !dead[pt.faces[i]]) {
          grown[pt.faces[i]] = 0;
          kept_handles_ = true;
        }
      dead = std::move(grown);
    }
    prepare_removal(dead, vf);
    r_.self_intersecting_faces_removed += remove(dead);
    ++r_.self_intersection_rounds;
  }

  // Faces `dead` as a mesh of their own: its topology, and per component its rims (sorted
  // vertex sets, in the mesh's numbering) and handles ((2 − χ − rims) / 2; −1 where not manifold).
  struct Patch {
    check::TopologyReport topo;
    std::vector<int> faces;                          // patch face → mesh face
    std::vector<int> global;                         // patch vertex → mesh vertex
    std::vector<std::vector<std::vector<int>>> rims;  // per component
    std::vector<int> handles;                        // per component
  };
  Patch patch_of(const std::vector<std::uint8_t>& dead) const {
    check::TopologyParams tp;
    tp.max_examples = std::numeric_limits<std::size_t>::max();
    Patch out;
    TriangleMesh patch;
    std::vector<int> local(m_.vertices.size(), -1);
    for (std::size_t f = 0; f < m_.triangles.size(); ++f) {
      if (!dead[f]) continue;
      std::array<int, 3> t = m_.triangles[f];
      for (int& v : t) {
        if (local[v] < 0) {
          local[v] = static_cast<int>(out.global.size());
          out.global.push_back(v);
          patch.vertices.push_back(m_.vertices[v]);
        }
        v = local[v];
      }
      patch.triangles.push_back(t);
      out.faces.push_back(static_cast<int>(f));
    }
    out.topo = check::topology(patch, tp);
    std::vector<int> component_of(patch.vertices.size(), -1);
    for (std::size_t f = 0; f < patch.triangles.size(); ++f)
      for (int v : patch.triangles[f]) component_of[v] = out.topo.components.face_component[f];
    out.rims.resize(out.topo.component_info.size());
    for (const auto& h : out.topo.holes) {
      std::vector<int> loop;
      for (int v : h.vertices) loop.push_back(out.global[v]);
      std::sort(loop.begin(), loop.end());
      out.rims[component_of[h.vertices[0]]].push_back(std::move(loop));
    }
    for (std::size_t c = 0; c < out.rims.size(); ++c) {
      const auto& info = out.topo.component_info[c];
      const int n = static_cast<int>(out.rims[c].size());
      out.handles.push_back(info.manifold() ? (2 - info.euler_characteristic - n) / 2 : -1);
    }
    return out;
  }

  // Before faces `dead` are removed: grows them so that no rim touches itself, and records the
  // rims (sorted vertex sets) of each patch of them that is an annulus (tubes_) or a sphere with
  // more holes (branched_), for fill_holes(). Both read the topology of the dead faces as a mesh
  // of their own (patch_of()):
  // - a rim that touches itself would leave a pinched vertex, whose split makes two loops of
  //   one; such a vertex is a non-manifold vertex of the patch (two fans), and its whole star
  //   goes too;
  // - an annulus is a manifold component with χ = 0 and two boundary loops. Removing it and
  //   closing its loops by two discs would cut a handle (a thin one that the patch wraps round)
  //   or split the component; fill_holes() closes them by one tube instead;
  // - likewise a sphere with n >= 3 holes (χ = 2 − n, a pair of pants where thin bone branches;
  //   *measured* on LIDC2: three of the five handles it lost went in such removals):
  //   fill_holes() closes it as one branched surface, while keep_topology() holds.
  //   A patch that has a handle itself (a tiny tunnel whose faces are among the crossing ones)
  //   is closed by discs: that handle is lost.
  void prepare_removal(std::vector<std::uint8_t>& dead, const VertexFaces& vf) {
    for (int pass = 0;; ++pass) {
      Patch pt = patch_of(dead);
      const check::TopologyReport& topo = pt.topo;
      if (topo.non_manifold_vertices.count > 0 && pass < 5) {
        for (const auto& l : topo.non_manifold_vertices.examples) vf.each(pt.global[l.vertices[0]], [&](int g) { dead[g] = 1; });
        continue;
      }
      for (std::size_t c = 0; c < pt.rims.size(); ++c) {
        auto& rims = pt.rims[c];
        const int n = static_cast<int>(rims.size());
        if (pt.handles[c] != 0 || n < 2) continue;
        if (n == 2) {
          tubes_.push_back({{std::move(rims[0]), std::move(rims[1])}, -1});
          continue;
        }
        if (keep_topology()) {
          branched_.push_back({std::move(rims), {}, {}, false, false});
          kept_handles_ = true;
        }
      }
      return;
    }
  }

  Eigen::Vector3d centroid(const std::vector<int>& vertices) const {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int v : vertices) c += m_.vertices[v];
    return c / static_cast<double>(std::max<std::size_t>(1, vertices.size()));
  }

  // For each branched patch whose tubes so far are in the mesh: cuts a hole into them where they
  // come nearest the next rim (the star of the nearest inner vertex they added, else their
  // nearest face) and records the pair for a tube, which the next call to fill_holes() makes.
  bool cut_branches() {
    std::vector<std::uint8_t> dead(m_.triangles.size(), 0);
    const VertexFaces vf(m_);
    bool any = false;
    for (std::size_t b = 0; b < branched_.size(); ++b) {
      Branched& br = branched_[b];
      if (!br.started || br.cut || br.rims.empty()) continue;
      const std::vector<int> rim = br.rims.back();
      const Eigen::Vector3d c = centroid(rim);
      std::set<std::array<int, 3>> own;
      for (auto t : br.faces) {
        std::sort(t.begin(), t.end());
        own.insert(t);
      }
      const auto is_own = [&](int f) {
        std::array<int, 3> t = m_.triangles[f];
        std::sort(t.begin(), t.end());
        return !dead[f] && own.count(t) > 0;
      };
      std::vector<int> cut_faces, rim_cut;
      double best = std::numeric_limits<double>::infinity();
      for (int v : br.centres) {
        if (v >= static_cast<int>(m_.vertices.size()) || !((m_.vertices[v] - c).norm() < best)) continue;
        std::vector<int> star;
        bool ok = true;
        vf.each(v, [&](int f) {
          star.push_back(f);
          ok = ok && is_own(f);
        });
        if (!ok || star.size() < 3) continue;
        best = (m_.vertices[v] - c).norm();
        cut_faces = star;
        rim_cut.clear();
        for (int f : star)
          for (int w : m_.triangles[f])
            if (w != v) rim_cut.push_back(w);
      }
      if (cut_faces.empty())
        for (const auto& t : br.faces) {  // no inner vertex: the nearest of the tubes' faces still there
          const double d = (centroid({t[0], t[1], t[2]}) - c).norm();
          if (!(d < best)) continue;
          vf.each(t[0], [&](int f) {
            if (has(m_.triangles[f], t[1]) && has(m_.triangles[f], t[2]) && is_own(f)) {
              best = d;
              cut_faces = {f};
              rim_cut = {t[0], t[1], t[2]};
            }
          });
        }
      if (cut_faces.empty()) {
        br.rims.clear();  // its tubes are gone: the rest gets discs
        continue;
      }
      std::sort(rim_cut.begin(), rim_cut.end());
      rim_cut.erase(std::unique(rim_cut.begin(), rim_cut.end()), rim_cut.end());
      for (int f : cut_faces) dead[f] = 1;
      tubes_.push_back({{std::move(rim_cut), rim}, static_cast<int>(b)});
      br.rims.pop_back();
      br.cut = true;
      any = true;
    }
    if (!any) return false;
    remove(dead);
    fill_pending_ = true;
    return true;
  }

  // Fills the loops the repair opened, and the input's loops up to the perimeter limit.
  bool fill_holes(const CheckReport& rep, const std::set<std::pair<int, int>>& input_rim) {
    if (rep.topology.holes.empty()) return false;
    if (cut_branches()) return true;
    const VertexFaces vf(m_);
    // The faces with a repeated index (the valid ones are in vf): few, and they have edges too.
    std::vector<int> odd;
    for (std::size_t f = 0; f < m_.triangles.size(); ++f)
      if (!check::detail::face_is_valid(m_.triangles[f], m_.vertices.size())) odd.push_back(static_cast<int>(f));
    std::unordered_map<std::pair<int, int>, int, EdgeHash> added;  // the edges of the patches added so far
    // The highest face with the undirected edge {a, b}; -1 where a patch added here has it, -2
    // where none has (found around a: a map of every edge of the mesh cost a sixth of the
    // repair on LIDC2, *measured*).
    const int nv_mesh = static_cast<int>(m_.vertices.size());
    const auto edge_face = [&](int a, int b) {
      if (added.count(key(a, b))) return -1;
      int best = -2;
      if (a != b && a >= 0 && a < nv_mesh)
        vf.each(a, [&](int g) {
          if (has(m_.triangles[g], b)) best = std::max(best, g);
        });
      for (int g : odd) {
        const auto& t = m_.triangles[g];
        for (int k = 0; k < 3; ++k)
          if (key(t[k], t[(k + 1) % 3]) == key(a, b)) best = std::max(best, g);
      }
      return best;
    };
    auto has_edge = [&edge_face](int a, int b) { return edge_face(a, b) != -2; };
    detail::FillParams fp;
    fp.min_radius_ratio = degenerate_rho_;
    fp.min_angle_deg = cp_.degenerate_min_angle_deg;
    fp.fairing_iterations = p_.fairing_iterations;
    std::size_t filled = 0, left = 0;
    double largest_left = 0.0;
    const std::size_t nv0 = m_.vertices.size();
    std::vector<Eigen::Vector3d> new_vertices;
    std::vector<std::array<int, 3>> new_faces;
    // The apex of the mesh face on each loop edge, and the mean edge length around each vertex.
    const auto around = [&](const std::vector<int>& loop, std::vector<int>& apex, std::vector<double>& len, double perimeter) {
      const int n = static_cast<int>(loop.size());
      apex.assign(n, -1);
      len.assign(n, 0.0);
      for (int i = 0; i < n; ++i) {
        const int a = loop[i], b = loop[(i + 1) % n];
        if (const int f = edge_face(a, b); f >= 0)
          for (int v : m_.triangles[f])
            if (v != a && v != b) apex[i] = v;
        double sum = 0;
        int cnt = 0;
        vf.each(a, [&](int f) {
          const auto& t = m_.triangles[f];
          for (int k = 0; k < 3; ++k)
            if (t[k] == a || t[(k + 1) % 3] == a) {
              sum += (m_.vertices[t[(k + 1) % 3]] - m_.vertices[t[k]]).norm();
              ++cnt;
            }
        });
        len[i] = cnt > 0 ? sum / cnt : perimeter / n;
      }
    };
    const auto add_patch = [&](const detail::HolePatch& patch) {
      // The patch's new vertices are numbered after the ones added by earlier patches.
      const int base = static_cast<int>(nv0 + new_vertices.size());
      for (auto t : patch.faces) {
        for (int& v : t)
          if (v >= static_cast<int>(nv0)) v = base + (v - static_cast<int>(nv0));
        new_faces.push_back(t);
        for (int k = 0; k < 3; ++k) added[key(t[k], t[(k + 1) % 3])] = -1;
      }
      for (const auto& p : patch.new_vertices) new_vertices.push_back(p);
      r_.hole_faces_added += patch.faces.size();
      r_.hole_vertices_added += patch.new_vertices.size();
    };
    // The rims the repair opened, by their sorted vertex sets.
    std::map<std::vector<int>, int> hole_of;
    for (std::size_t h = 0; h < rep.topology.holes.size(); ++h) {
      std::vector<int> sorted = rep.topology.holes[h].vertices;
      std::sort(sorted.begin(), sorted.end());
      hole_of.emplace(std::move(sorted), static_cast<int>(h));
    }
    const auto hole = [&hole_of](const std::vector<int>& rim) {
      const auto it = hole_of.find(rim);
      return it == hole_of.end() ? -1 : it->second;
    };
    const auto all_open = [&hole](const Branched& br) {
      return std::all_of(br.rims.begin(), br.rims.end(), [&](const std::vector<int>& r) { return hole(r) >= 0; });
    };
    // A branched patch starts with a tube between its two rims farthest apart.
    for (std::size_t b = 0; b < branched_.size(); ++b) {
      Branched& br = branched_[b];
      if (br.started || br.rims.size() < 3) continue;
      if (!all_open(br)) {
        br.rims.clear();  // no longer what the removal left: discs
        continue;
      }
      std::vector<Eigen::Vector3d> centre;
      for (const auto& r : br.rims) centre.push_back(centroid(r));
      std::size_t bi = 0, bj = 1;
      for (std::size_t i = 0; i < centre.size(); ++i)
        for (std::size_t j = i + 1; j < centre.size(); ++j)
          if ((centre[i] - centre[j]).norm() > (centre[bi] - centre[bj]).norm()) bi = i, bj = j;
      tubes_.push_back({{br.rims[bi], br.rims[bj]}, static_cast<int>(b)});
      br.rims.erase(br.rims.begin() + static_cast<std::ptrdiff_t>(bj));
      br.rims.erase(br.rims.begin() + static_cast<std::ptrdiff_t>(bi));
    }
    // The two rims of an annulus that the last removal opened, or of a branch: one tube.
    std::vector<std::uint8_t> done(rep.topology.holes.size(), 0);
    for (const Tube& tube : tubes_) {
      const int found[2] = {hole(tube.rims[0]), hole(tube.rims[1])};
      bool tube_ok = found[0] >= 0 && found[1] >= 0 && found[0] != found[1] && !done[found[0]] && !done[found[1]];
      detail::HolePatch patch;
      if (tube_ok) {
        const auto& ha = rep.topology.holes[found[0]];
        const auto& hb = rep.topology.holes[found[1]];
        std::vector<int> apex_a, apex_b;
        std::vector<double> len_a, len_b;
        around(ha.vertices, apex_a, len_a, ha.perimeter_mm);
        around(hb.vertices, apex_b, len_b, hb.perimeter_mm);
        tube_ok = detail::fill_tube(m_, ha.vertices, hb.vertices, apex_a, apex_b, len_a, len_b, has_edge, fp, patch);
      }
      if (!tube_ok) {
        if (tube.branched >= 0) branched_[tube.branched].rims.clear();  // the rest of it: discs
        continue;
      }
      const std::size_t first_face = new_faces.size();
      const int first_vertex = static_cast<int>(nv0 + new_vertices.size());
      add_patch(patch);
      done[found[0]] = done[found[1]] = 1;
      filled += 2;
      ++r_.tubes_filled;
      if (tube.branched >= 0) {
        Branched& br = branched_[tube.branched];
        if (br.started) ++r_.branches_joined;
        br.started = true;
        br.cut = false;
        br.faces.insert(br.faces.end(), new_faces.begin() + static_cast<std::ptrdiff_t>(first_face), new_faces.end());
        for (int v = first_vertex; v < static_cast<int>(nv0 + new_vertices.size()); ++v) br.centres.push_back(v);
      }
    }
    tubes_.clear();
    // The rims a branched patch still has to join stay open (a hole is cut for the next one
    // first thing next call); a rim that is no longer there gives up the rest.
    for (Branched& br : branched_) {
      if (!br.started || br.rims.empty()) continue;
      if (!all_open(br)) {
        br.rims.clear();
        continue;
      }
      for (const auto& r : br.rims)
        if (const int h = hole(r); h >= 0) done[h] = 1;
      fill_pending_ = true;
    }
    branched_.erase(std::remove_if(branched_.begin(), branched_.end(), [](const Branched& br) { return br.rims.empty(); }),
                    branched_.end());
    for (std::size_t hi = 0; hi < rep.topology.holes.size(); ++hi) {
      if (done[hi]) continue;
      const auto& h = rep.topology.holes[hi];
      const std::vector<int>& loop = h.vertices;
      const int n = static_cast<int>(loop.size());
      bool from_input = true;
      for (int i = 0; i < n && from_input; ++i)
        from_input = input_rim.count(key(origin_[loop[i]], origin_[loop[(i + 1) % n]])) > 0;
      if (from_input && !(h.perimeter_mm <= p_.max_hole_perimeter_mm)) {
        ++left;
        largest_left = std::max(largest_left, h.perimeter_mm);
        continue;
      }
      std::vector<int> apex;
      std::vector<double> len;
      around(loop, apex, len, h.perimeter_mm);
      if (n == 3) {  // a closing triangle must not duplicate an existing face
        bool dup = false;
        vf.each(loop[0], [&](int f) { dup = dup || (has(m_.triangles[f], loop[1]) && has(m_.triangles[f], loop[2])); });
        if (dup) {
          ++left;
          continue;
        }
      }
      detail::HolePatch patch;
      if (!detail::fill_hole(m_, loop, apex, len, has_edge, fp, patch)) {
        ++left;
        continue;
      }
      add_patch(patch);
      ++filled;
    }
    for (const auto& p : new_vertices) {
      m_.vertices.push_back(p);
      origin_.push_back(static_cast<int>(origin_.size()));
    }
    for (const auto& t : new_faces) m_.triangles.push_back(t);
    r_.holes_filled += filled;
    r_.holes_left = left;
    r_.largest_hole_left_mm = largest_left;
    return filled > 0;
  }

  // Consistent orientation per component with inconsistent edges: a breadth-first search sets
  // each face's flip so that neighbours agree, then the smaller of the two classes is flipped.
  bool orient(const CheckReport& rep) {
    if (rep.topology.inconsistent_edges.count == 0) return false;
    const int nf = static_cast<int>(m_.triangles.size());
    const auto& comp = rep.topology.components.face_component;
    std::vector<std::uint8_t> use(nf, 1), wanted(rep.topology.components.count, 0);
    for (std::size_t c = 0; c < rep.topology.component_info.size(); ++c)
      wanted[c] = rep.topology.component_info[c].inconsistent_edges > 0 && rep.topology.component_info[c].non_manifold_edges == 0;
    const auto table = check::detail::build_edge_table(m_, use);
    // Face → its (up to 3) two-face edges.
    std::vector<std::vector<int>> face_edges(nf);
    for (std::size_t e = 0; e < table.edges.size(); ++e)
      if (table.edges[e].count == 2)
        for (int k = 0; k < 2; ++k) face_edges[table.edge_faces[table.edges[e].begin + k]].push_back(static_cast<int>(e));
    std::vector<int> flip(nf, -1);
    std::size_t flipped = 0;
    for (int seed = 0; seed < nf; ++seed) {
      if (flip[seed] >= 0 || !wanted[comp[seed]]) continue;
      std::vector<int> members{seed}, queue{seed};
      flip[seed] = 0;
      while (!queue.empty()) {
        const int f = queue.back();
        queue.pop_back();
        for (int e : face_edges[f]) {
          const auto& E = table.edges[e];
          const int i = table.edge_faces[E.begin] == f ? 0 : 1;
          const int g = table.edge_faces[E.begin + 1 - i];
          const int fwd_f = table.edge_forward[E.begin + i], fwd_g = table.edge_forward[E.begin + 1 - i];
          const int want = flip[f] ^ fwd_f ^ fwd_g ^ 1;
          if (flip[g] < 0) {
            flip[g] = want;
            members.push_back(g);
            queue.push_back(g);
          }
        }
      }
      std::size_t ones = 0;
      for (int f : members) ones += flip[f];
      const int flip_value = ones * 2 <= members.size() ? 1 : 0;
      for (int f : members)
        if (flip[f] == flip_value) {
          std::swap(m_.triangles[f][1], m_.triangles[f][2]);
          ++flipped;
        }
    }
    r_.faces_flipped += flipped;
    return flipped > 0;
  }

  bool flip_inward(const CheckReport& rep) {
    if (rep.inward_shells.count == 0) return false;
    std::vector<std::uint8_t> flip_comp(rep.topology.components.count, 0);
    for (int f : all_faces(rep.inward_shells)) flip_comp[rep.topology.components.face_component[f]] = 1;
    for (std::size_t f = 0; f < m_.triangles.size(); ++f)
      if (flip_comp[rep.topology.components.face_component[f]]) std::swap(m_.triangles[f][1], m_.triangles[f][2]);
    r_.shells_flipped += rep.inward_shells.count;
    return true;
  }

  bool remove_tiny(const CheckReport& rep) {
    if (rep.tiny_shells.count == 0) return false;
    std::vector<std::uint8_t> drop(rep.topology.components.count, 0), dead(m_.triangles.size(), 0);
    for (int f : all_faces(rep.tiny_shells)) drop[rep.topology.components.face_component[f]] = 1;
    for (std::size_t f = 0; f < m_.triangles.size(); ++f) dead[f] = drop[rep.topology.components.face_component[f]];
    r_.component_faces_removed += remove(dead);
    r_.components_removed += rep.tiny_shells.count;
    return true;
  }

  // Removes faces dead[f] from m_ (keeping the order of the others), and tells local_.
  std::size_t remove(const std::vector<std::uint8_t>& dead) {
    local_.faces_removed(dead);
    intersections_.faces_removed(dead);
    return remove_faces(m_, dead);
  }
  // check_mesh(m_, cheap) as far as the fixers before the self-intersection step and the gate's
  // rules other than the shells' read it: kept up to date by local_ where it can (see
  // local_check.h; the shells' rules decide nothing there, see run()), else the whole check.
  CheckReport quick_check(const check::CheckParams& cheap) {
    if (std::optional<CheckReport> r = local_.update(m_)) return std::move(*r);
    return check::check_mesh(m_, cheap);
  }

  // check_mesh(m_, cp_): the checks without intersections in full, the intersections kept up
  // to date by intersections_ where they can be (*measured*: the whole test was two thirds of
  // the full check on the reconstructions, and most of it on marching-cubes surfaces, whose
  // flat patches send the predicates to exact arithmetic), else the whole check.
  CheckReport full_check(const check::CheckParams& cheap) {
    if (std::optional<check::SelfIntersectionReport> si = intersections_.update(m_)) {
      CheckReport rep = check::check_mesh(m_, cheap);
      rep.self_intersections = std::move(*si);
      rep.self_intersections_checked = true;
      return rep;
    }
    CheckReport rep = check::check_mesh(m_, cp_);
    intersections_.store(m_, rep.self_intersections);
    return rep;
  }

  TriangleMesh m_;
  RepairParams p_;
  bool keep_handles_ = true;
  bool kept_handles_ = false;
  bool passed_ = false;
  bool past_rules_ = false;
  RepairReport r_;
  std::vector<int> origin_;  // vertex → the input vertex it came from (itself for added ones)
  struct Move {
    int v = -1;                    // the vertex moved (of a collapse: the one kept)
    Eigen::Vector3d old_position = Eigen::Vector3d::Zero();  // where it was
    int gone = -1;                 // of a collapse: the vertex merged into v
    int faces[2] = {-1, -1};       // of a flip or split: the two faces, what they were, and its edge
    std::array<int, 3> old_faces[2] = {};
    std::pair<int, int> edge;      // the edge flipped or split
    int added[2] = {-1, -1};       // of a split: the two faces appended
    // What an undone split's appended faces become: invalid (a repeated index), removed next round.
    std::array<int, 3> no_face() const { return {old_faces[0][0], old_faces[0][0], old_faces[0][0]}; }
  };
  std::vector<Move> moves_;        // this round's collapses, flips, relocations and splits
  std::set<std::pair<int, int>> banned_collapses_;  // collapses undone (they made an intersection)
  std::set<std::pair<int, int>> banned_flips_;      // edges whose flip was undone (likewise)
  bool fill_pending_ = false;  // a removal of degenerate faces opened holes: fill them next round
  // Two rims to join by a tube (sorted vertex sets), and the branched patch it belongs to (or -1).
  struct Tube {
    std::array<std::vector<int>, 2> rims;
    int branched = -1;
  };
  std::vector<Tube> tubes_;  // the annuli the last removal opened, and branches cut for joining
  // A removal that was a sphere with n >= 3 holes (χ = 2 − n): its first two rims are joined by a
  // tube, then each further rim by a tube to a hole cut into what is there, one per two rounds.
  struct Branched {
    std::vector<std::vector<int>> rims;      // sorted vertex sets: all before the first tube, then the ones left
    std::vector<std::array<int, 3>> faces;   // the tubes' faces so far
    std::vector<int> centres;                // their new vertices (inner ones), where a hole is cut
    bool started = false;                    // the first tube is in the mesh
    bool cut = false;                        // a hole for the next rim is cut, its tube pending
  };
  std::vector<Branched> branched_;
  // Edges whose split was undone (it made an intersection): not split again; a face that no
  // other fix mends there is removed and refilled instead (*measured*: retrying with half the
  // reach, as a move does, took headsq from 140 to 162 repair rounds with the same genus).
  std::set<std::pair<int, int>> banned_splits_;
  std::vector<std::uint8_t> undone_moves_;  // vertex → its relocations undone (they made an intersection)
  static constexpr int kMoveTries = 3;  // a vertex's reach halves with each undone move; none after this many
  static constexpr double kRemovalBudget = 0.02;  // of the input's faces, for removals around bad faces
  bool si_given_up_ = false;
  detail::LocalCheck local_{check::CheckParams{}};  // set to cp_'s thresholds by the constructor
  detail::LocalIntersections intersections_{check::CheckParams{}};  // likewise
  std::size_t si_removed_before_ = 0, holes_before_si_ = 0, hole_faces_before_si_ = 0, hole_vertices_before_si_ = 0,
              tubes_before_si_ = 0, branches_before_si_ = 0;
};

}  // namespace

RepairResult repair_mesh(const TriangleMesh& mesh, const RepairParams& params) {
  params.validate();
  Stopwatch watch;
  const auto rep = std::make_unique<Repairer>(mesh, params, true);
  RepairResult out;
  RepairReport& r = rep->report();
  r.input_vertices = mesh.vertices.size();
  r.input_faces = mesh.triangles.size();
  check::CheckParams cp = rep->cp_;
  cp.max_examples = params.check.max_examples;
  const check::GateParams full_gate = check::GateParams::for_profile(params.profile);
  const bool other_thresholds = cp.degenerate_radius_ratio != params.check.degenerate_radius_ratio ||
                                cp.degenerate_min_angle_deg != params.check.degenerate_min_angle_deg;
  double final_check_seconds = 0.0;
  const auto check_outside = [&final_check_seconds](const TriangleMesh& m, const check::CheckParams& c) {
    Stopwatch w;
    check::CheckReport out = check::check_mesh(m, c);
    final_check_seconds += w.seconds();
    return out;
  };
  // The input's check with every example: the first round's, from which the reported one is cut.
  const CheckReport input_full = check_outside(mesh, rep->cp_);
  out.check = truncated(input_full, cp.max_examples);
  r.input_gate = check::apply_gate(out.check, full_gate);
  const bool structurally_ok = check::apply_gate(out.check, rep->gate_).passed;
  const bool shapes_to_improve =  // (indices are valid on a mesh that passes)
      structurally_ok && params.shape_radius_ratio > 0 && !faces_below_radius_ratio(mesh, params.shape_radius_ratio).empty();
  if (structurally_ok && !shapes_to_improve) {
    r.input_passed_gate = true;
    out.mesh = mesh;
  } else {
    rep->run(&input_full);
    // The rules that keep handles (a removal's rings stop short of a whole handle, a branched
    // patch is closed as one) can leave a fold that the later rounds do not resolve, or make
    // them take most of a small mesh (*measured* on a theta of rods eight vertices round with
    // 3-6 rings of neighbourhood: 83 % to all of its faces, against 15-30 % without the rules;
    // on TotalSegmentator at cover seed 3, 223 handles of 228 kept against 226 without them):
    // when the gate still fails, or the intersections needed the rounds past those rules and
    // handles were lost all the same, the repair runs again from the input without them, and
    // the output is the second run's where it passes the gate and keeps as many handles (or the
    // first failed the gate too).
    Repairer* used = rep.get();
    std::unique_ptr<Repairer> again;
    if (rep->kept_handles_in_vain(mesh)) {
      again = std::make_unique<Repairer>(mesh, params, false);
      RepairReport& r2 = again->report();
      r2.input_vertices = r.input_vertices;
      r2.input_faces = r.input_faces;
      r2.input_gate = r.input_gate;
      again->run(&input_full);
      const bool better = again->passed() && (!rep->passed() || Repairer::handles(again->mesh()) >= Repairer::handles(rep->mesh()));
      if (better || (!again->passed() && !rep->passed())) {
        r2.handle_rules_dropped = true;
        r2.rounds += r.rounds;
        r2.check_seconds += r.check_seconds;
        r2.quick_check_seconds += r.quick_check_seconds;
        r = r2;
        used = again.get();
      }
    }
    used->finish();
    r.unreferenced_vertices_removed = used->report().unreferenced_vertices_removed;
    out.mesh = used->mesh();
    r.changed = out.mesh.vertices != mesh.vertices || out.mesh.triangles != mesh.triangles;
    if (!r.changed) {
      out.mesh = mesh;
    } else if (!other_thresholds) {
      out.check = check_outside(out.mesh, cp);
    }
  }
  // The check that is reported uses the caller's degenerate thresholds (min_radius_ratio and min_angle_deg only
  // widens what the repair fixes); the gates are those of that check. (Where they differ, the
  // output's check above is skipped, and the input's is the first one's with those thresholds.)
  if (other_thresholds) {
    cp.degenerate_radius_ratio = params.check.degenerate_radius_ratio;
    cp.degenerate_min_angle_deg = params.check.degenerate_min_angle_deg;
    out.check = r.changed ? check_outside(out.mesh, cp) : with_degenerate_thresholds(input_full, mesh, cp);
    r.input_gate = check::apply_gate(r.changed ? with_degenerate_thresholds(input_full, mesh, cp) : out.check, full_gate);
  }
  if (params.min_radius_ratio > 0 || params.min_angle_deg > 0)
    for (const auto& t : out.mesh.triangles) {
      const auto &a = out.mesh.vertices[t[0]], &b = out.mesh.vertices[t[1]], &c = out.mesh.vertices[t[2]];
      r.shape_faces_left += check::radius_ratio(a, b, c) < params.min_radius_ratio ||
                            (params.min_angle_deg > 0 && check::min_angle_deg(a, b, c) < params.min_angle_deg);
    }
  // Holes left: those of the output (a loop the last fill skipped may have gone since).
  r.holes_left = out.check.topology.holes.size();
  r.largest_hole_left_mm = 0.0;
  for (const auto& h : out.check.topology.holes) r.largest_hole_left_mm = std::max(r.largest_hole_left_mm, h.perimeter_mm);
  r.output_gate = check::apply_gate(out.check, full_gate);
  r.output_vertices = out.mesh.vertices.size();
  r.output_faces = out.mesh.triangles.size();
  r.final_check_seconds = final_check_seconds;
  r.seconds = watch.seconds();
  out.report = r;
  return out;
}

nlohmann::json to_json(const RepairReport& r) {
  return {{"input_passed_gate", r.input_passed_gate},
          {"changed", r.changed},
          {"rounds", r.rounds},
          {"invalid_faces_removed", r.invalid_faces_removed},
          {"vertices_merged", r.vertices_merged},
          {"duplicate_faces_removed", r.duplicate_faces_removed},
          {"fin_faces_removed", r.fin_faces_removed},
          {"vertices_split", r.vertices_split},
          {"t_junctions_split", r.t_junctions_split},
          {"degenerate_edges_collapsed", r.degenerate_edges_collapsed},
          {"degenerate_edges_flipped", r.degenerate_edges_flipped},
          {"degenerate_edges_split", r.degenerate_edges_split},
          {"degenerate_vertices_moved", r.degenerate_vertices_moved},
          {"degenerate_faces_removed", r.degenerate_faces_removed},
          {"shape_faces_left", r.shape_faces_left},
          {"self_intersection_rounds", r.self_intersection_rounds},
          {"self_intersecting_faces_removed", r.self_intersecting_faces_removed},
          {"self_intersections_unresolved", r.self_intersections_unresolved},
          {"shell_intersections_left", r.shell_intersections_left},
          {"holes_filled", r.holes_filled},
          {"tubes_filled", r.tubes_filled},
          {"branches_joined", r.branches_joined},
          {"handle_rules_dropped", r.handle_rules_dropped},
          {"hole_faces_added", r.hole_faces_added},
          {"hole_vertices_added", r.hole_vertices_added},
          {"holes_left", r.holes_left},
          {"largest_hole_left_mm", r.largest_hole_left_mm},
          {"faces_flipped", r.faces_flipped},
          {"shells_flipped", r.shells_flipped},
          {"components_removed", r.components_removed},
          {"component_faces_removed", r.component_faces_removed},
          {"unreferenced_vertices_removed", r.unreferenced_vertices_removed},
          {"input", {{"vertices", r.input_vertices}, {"faces", r.input_faces}}},
          {"output", {{"vertices", r.output_vertices}, {"faces", r.output_faces}}},
          {"input_gate", check::to_json(r.input_gate)},
          {"output_gate", check::to_json(r.output_gate)},
          {"seconds", r.seconds},
          {"check_seconds", r.check_seconds},
          {"quick_check_seconds", r.quick_check_seconds},
          {"final_check_seconds", r.final_check_seconds}};
}

std::string format_report(const RepairReport& r) {
  std::ostringstream s;
  if (r.input_passed_gate) {
    s << "input passes the " << check::to_string(r.input_gate.profile) << " gate's structural rules: unchanged\n";
  } else if (!r.changed) {
    s << "no repair applies: unchanged\n";
  }
  const nlohmann::json j = to_json(r);
  const char* counters[] = {"invalid_faces_removed", "vertices_merged", "duplicate_faces_removed", "fin_faces_removed",
                            "vertices_split", "t_junctions_split", "degenerate_edges_collapsed",
                            "degenerate_edges_flipped", "degenerate_edges_split", "degenerate_vertices_moved", "degenerate_faces_removed", "shape_faces_left", "self_intersection_rounds", "self_intersecting_faces_removed",
                            "holes_filled", "tubes_filled", "branches_joined", "hole_faces_added", "hole_vertices_added", "holes_left", "faces_flipped",
                            "shells_flipped", "components_removed", "component_faces_removed",
                            "unreferenced_vertices_removed"};
  for (const char* c : counters)
    if (j[c].get<std::size_t>() > 0) {
      s << "  " << c;
      for (std::size_t k = std::string(c).size(); k < 34; ++k) s << ' ';
      s << j[c].get<std::size_t>() << "\n";
    }
  if (r.holes_left > 0) s << "  largest hole left                  " << r.largest_hole_left_mm << " mm\n";
  if (r.shell_intersections_left > 0)
    s << "  intersections between shells left  " << r.shell_intersections_left << " (a boolean union is not done)\n";
  if (r.handle_rules_dropped)
    s << "  ran again without the rules that keep handles (the first run did not pass the gate)\n";
  if (r.self_intersections_unresolved)
    s << "  self-intersections unresolved after " << r.self_intersection_rounds << " rounds (removals undone)\n";
  s << "  vertices " << r.input_vertices << " -> " << r.output_vertices << ", faces " << r.input_faces << " -> "
    << r.output_faces << ", " << r.rounds << " rounds, " << r.seconds << " s\n";
  return s.str();
}

}  // namespace ctmesh::repair
