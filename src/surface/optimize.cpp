#include "surface/optimize.h"

#include "core/errors.h"
#include "check/measures.h"
#include "check/self_intersections.h"
#include "core/timer.h"
#include "surface/internal.h"

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <limits>
#include <cmath>
#include <numeric>
#include <sstream>

namespace ctmesh::surface {

void OptimizeParams::validate() const {
  auto fail = [](const char* field, double v, const char* range) {
    std::ostringstream s;
    s << "OptimizeParams." << field << " = " << v << " is outside " << range;
    throw InvalidParameter(s.str());
  };
  if (rounds_before_split < 0) fail("rounds_before_split", rounds_before_split, "[0, inf)");
  if (rounds_after_split < 0) fail("rounds_after_split", rounds_after_split, "[0, inf)");
  if (!(relax_lambda > 0 && relax_lambda <= 1)) fail("relax_lambda", relax_lambda, "(0, 1]");
  if (projection_neighbours < 6) fail("projection_neighbours", projection_neighbours, "[6, inf)");
  if (!(flip_max_dihedral_deg > 0 && flip_max_dihedral_deg <= 180)) fail("flip_max_dihedral_deg", flip_max_dihedral_deg, "(0, 180]");
  if (!(triangle_budget_rel >= 0 && std::isfinite(triangle_budget_rel))) fail("triangle_budget_rel", triangle_budget_rel, "[0, inf)");
  if (split_passes < 1) fail("split_passes", split_passes, "[1, inf)");
  if (untangle_rounds < 0) fail("untangle_rounds", untangle_rounds, "[0, inf)");
  if (untangle_patience < 1) fail("untangle_patience", untangle_patience, "[1, inf)");
  if (sag_iterations < 1) fail("sag_iterations", sag_iterations, "[1, inf)");
  if (!(off_data_spacings >= 0)) fail("off_data_spacings", off_data_spacings, "[0, inf]");
  if (!(cap_flip_radius_ratio >= 0 && cap_flip_radius_ratio < 1)) fail("cap_flip_radius_ratio", cap_flip_radius_ratio, "[0, 1)");
}

namespace {

using Vec = Eigen::Vector3d;
inline Vec ev(const HalfedgeMesh::Point& p) { return Vec(p[0], p[1], p[2]); }
inline HalfedgeMesh::Point om(const Vec& v) { return HalfedgeMesh::Point(v.x(), v.y(), v.z()); }

constexpr double kPi = 3.14159265358979323846;

class Optimiser {
 public:
  Optimiser(const detail::CoverSolver& solver, HalfedgeMesh& m, const OptimizeParams& p, OptimizeReport& rep)
      : solver_(solver), m_(m), p_(p), rep_(rep) {
    // The cap planes: cap samples close a bone cut by the first or last slice (grid frame, the
    // slices along z), so nothing of the surface belongs beyond them. Fits of the sharp rim
    // there overshoot (*measured* on headsq, 3.2 mm pixels: vertices up to 4.8 mm beyond).
    const PointCloud& cl = solver.cloud();
    double z_other_lo = std::numeric_limits<double>::infinity(), z_other_hi = -z_other_lo;
    double z_cap_lo = z_other_lo, z_cap_hi = z_other_hi;
    for (std::size_t i = 0; i < cl.size(); ++i) {
      const double z = cl.points[i].z();
      if (i < cl.source.size() && cl.source[i] == PointSource::cap) {
        z_cap_lo = std::min(z_cap_lo, z);
        z_cap_hi = std::max(z_cap_hi, z);
      } else {
        z_other_lo = std::min(z_other_lo, z);
        z_other_hi = std::max(z_other_hi, z);
      }
    }
    if (z_cap_lo <= z_other_lo) z_lo_ = z_cap_lo;
    if (z_cap_hi >= z_other_hi) z_hi_ = z_cap_hi;
  }

  /// x with its height clamped between the cap planes (where there are caps).
  Vec inside_caps(Vec x) const {
    x.z() = std::clamp(x.z(), z_lo_, z_hi_);
    return x;
  }

  Vec face_normal(HalfedgeMesh::FaceHandle f) const {
    auto h = m_.halfedge_handle(f);
    const Vec a = ev(m_.point(m_.from_vertex_handle(h)));
    const Vec b = ev(m_.point(m_.to_vertex_handle(h)));
    const Vec c = ev(m_.point(m_.to_vertex_handle(m_.next_halfedge_handle(h))));
    return (b - a).cross(c - a);
  }

  std::vector<Vec> vertex_normals() const {
    std::vector<Vec> n(m_.n_vertices(), Vec::Zero());
    for (auto f : m_.faces()) {
      const Vec fn = face_normal(f);
      for (auto v : m_.fv_range(f)) n[static_cast<std::size_t>(v.idx())] += fn;
    }
    for (auto& x : n) x = x.norm() > 0 ? x.normalized() : Vec::UnitZ();
    return n;
  }

  /// Re-projects the given positions onto local fits; stores curvature; returns positions.
  /// `max_move` (optional, per position): a projection that would move farther is not applied
  /// (it would cross a thin plate or fold the mesh; seen on coarse real CT).
  void project_all(std::vector<Vec>& pos, const std::vector<Vec>& normals, bool record,
                   const std::vector<double>* max_move = nullptr) {
    const std::size_t nv = pos.size();
    kappa_.assign(nv, 0.0);
    fit_normal_.assign(nv, Vec::UnitZ());
    fits_.assign(nv, detail::LocalFit{});
    std::vector<double> moved(nv, 0.0);
    std::vector<char> failed(nv, 0);
    off_data_.assign(nv, 0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nv), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        detail::AlgebraicSphere sphere;
        detail::CoverSolver::Nearest nearest;
        const detail::LocalFit f = solver_.fit_near(pos[i], normals[i], p_.projection_neighbours,
                                                    p_.project_on_sphere ? &sphere : nullptr, &nearest);
        off_data_[i] = is_off_data(nearest) ? 1 : 0;
        if (!f.valid || off_data_[i]) {
          failed[i] = 1;
          fit_normal_[i] = normals[i];
          continue;
        }
        const bool on_sphere = p_.project_on_sphere && sphere.valid;
        const Vec q = on_sphere ? sphere.project(pos[i]) : f.project(pos[i]);
        // Guard against a fit that would throw the vertex far away (bad support).
        if ((q - pos[i]).norm() > 4 * f.scale || (max_move && (q - pos[i]).norm() > (*max_move)[i])) {
          failed[i] = 1;
          fit_normal_[i] = normals[i];
          continue;
        }
        moved[i] = (q - pos[i]).norm();
        pos[i] = q;
        fit_normal_[i] = on_sphere ? sphere.normal_at(q) : f.normal_at(q);
        fits_[i] = f;
        kappa_[i] = f.max_abs_curvature();
      }
    });
    if (record) {
      double s = 0;
      std::size_t nf = 0;
      for (std::size_t i = 0; i < nv; ++i) {
        s += moved[i];
        nf += failed[i] ? 1 : 0;
      }
      rep_.mean_projection_mm = nv ? s / static_cast<double>(nv) : 0.0;
      rep_.projection_failures = nf;
    }
  }

  /// No cloud point within off_data_spacings mean spacings. Cap and rim samples are strided
  /// (sample_stride_px), sparse by design: a vertex nearest to one is not off the data.
  bool is_off_data(const detail::CoverSolver::Nearest& nearest) const {
    if (!(p_.off_data_spacings > 0) || nearest.distance_mm <= p_.off_data_spacings * solver_.mean_spacing_mm())
      return false;
    const PointCloud& cl = solver_.cloud();
    return !(nearest.index < cl.source.size() && is_closing_sample(cl.source[nearest.index]));
  }

  std::vector<Vec> positions() const {
    std::vector<Vec> pos(m_.n_vertices());
    for (auto v : m_.vertices()) pos[static_cast<std::size_t>(v.idx())] = ev(m_.point(v));
    return pos;
  }
  void set_positions(const std::vector<Vec>& pos) {
    for (auto v : m_.vertices()) m_.set_point(v, om(inside_caps(pos[static_cast<std::size_t>(v.idx())])));
  }

  /// Tangential relaxation (Jacobi, λ) followed by re-projection onto the local fit.
  void relax() {
    const std::vector<Vec> n = vertex_normals();
    const std::vector<Vec> old = positions();
    std::vector<Vec> pos(old.size()), centroid(old);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, old.size()), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        const HalfedgeMesh::VertexHandle vh(static_cast<int>(i));
        Vec c = Vec::Zero();
        int k = 0;
        for (auto w : m_.vv_range(vh)) {
          c += old[static_cast<std::size_t>(w.idx())];
          ++k;
        }
        if (k == 0) {
          pos[i] = old[i];
          continue;
        }
        const Vec d = c / k - old[i];
        pos[i] = old[i] + p_.relax_lambda * (d - d.dot(n[i]) * n[i]);
        centroid[i] = c / k;
      }
    });
    project_all(pos, n, true, &half_mean_edges(old));
    // No cloud point near the vertex (a spike or a sheet the cover or the relaxation left off the
    // data): no fit to follow, so it takes its 1-ring's centroid (a full Laplacian step).
    std::size_t off = 0;
    for (std::size_t i = 0; i < pos.size(); ++i)
      if (off_data_[i]) {
        pos[i] = centroid[i];
        ++off;
      }
    rep_.off_data_vertices = off;
    set_positions(pos);
    guard(old);
  }

  /// Half the mean incident edge length per vertex (the projection move limit).
  const std::vector<double>& half_mean_edges(const std::vector<Vec>& pos) {
    limit_.assign(pos.size(), std::numeric_limits<double>::infinity());
    for (auto v : m_.vertices()) {
      double s = 0;
      int k = 0;
      for (auto w : m_.vv_range(v)) {
        s += (pos[static_cast<std::size_t>(w.idx())] - pos[static_cast<std::size_t>(v.idx())]).norm();
        ++k;
      }
      if (k) limit_[static_cast<std::size_t>(v.idx())] = 0.5 * s / k;
    }
    return limit_;
  }

  static double angle_at(const Vec& apex, const Vec& a, const Vec& b) {
    const Vec u = a - apex, v = b - apex;
    return std::atan2(u.cross(v).norm(), u.dot(v));
  }

  /// Delaunay-style flips restricted to nearly flat edges (§9.5a); returns flips done.
  /// After the first pass only the edges that a flip may have made flippable are tested again
  /// (`dirty`): the test of an edge reads the positions of its four vertices (fixed here), the
  /// valences of its ends and the adjacency of its opposite vertices, and a flip of a-b into c-d
  /// changes those only for the edges of the faces at a, b, c and d. A clean edge was refused at
  /// its last test and would be refused again, so the flips are those of testing every edge.
  std::size_t flips() {
    const double cos_max = std::cos(p_.flip_max_dihedral_deg * kPi / 180.0);
    std::size_t total = 0;
    std::vector<std::uint8_t> dirty(m_.n_edges(), 1);
    for (int pass = 0; pass < 10; ++pass) {
      std::size_t done = 0;
      for (auto e : m_.edges()) {
        if (!dirty[static_cast<std::size_t>(e.idx())]) continue;
        dirty[static_cast<std::size_t>(e.idx())] = 0;
        // The geometric tests first: they refuse most edges, and cost less than OpenMesh's
        // circulations of is_flip_ok() and valence() (8 % of a reconstruction's CPU when they
        // came first). All are pure tests, so their order does not change which edges flip.
        // The mesh is closed: both halfedges have a face, and next_halfedge_handle() its corner.
        const auto h0 = m_.halfedge_handle(e, 0), h1 = m_.halfedge_handle(e, 1);
        if (m_.is_boundary(h0) || m_.is_boundary(h1)) continue;  // is_flip_ok() refuses them too
        const auto vi = m_.from_vertex_handle(h0), vj = m_.to_vertex_handle(h0);
        const auto vk = m_.to_vertex_handle(m_.next_halfedge_handle(h0));
        const auto vl = m_.to_vertex_handle(m_.next_halfedge_handle(h1));
        const Vec pi = ev(m_.point(vi)), pj = ev(m_.point(vj)), pk = ev(m_.point(vk)), pl = ev(m_.point(vl));
        if (angle_at(pk, pi, pj) + angle_at(pl, pi, pj) <= kPi + 1e-9) continue;
        const Vec n0 = (pj - pi).cross(pk - pi), n1 = (pi - pj).cross(pl - pj);
        if (n0.dot(n1) < cos_max * n0.norm() * n1.norm()) continue;
        // New faces (k, i, l) and (l, j, k) must keep the orientation of the old ones.
        const Vec a = (pi - pk).cross(pl - pk), b = (pj - pl).cross(pk - pl);
        const Vec ref = n0 + n1;
        if (a.dot(ref) <= 0 || b.dot(ref) <= 0) continue;
        if (m_.valence(vi) <= 4 || m_.valence(vj) <= 4) continue;
        if (!m_.is_flip_ok(e)) continue;
        m_.flip(e);
        ++done;
        for (auto v : {vi, vj, vk, vl})
          for (auto f : m_.vf_range(v))
            for (auto g : m_.fe_range(f)) dirty[static_cast<std::size_t>(g.idx())] = 1;
      }
      total += done;
      if (done == 0) break;
    }
    rep_.flips += total;
    return total;
  }

  /// Splits the edges of largest κ·ℓ², at most `quota`, no two in one face.
  std::size_t split(std::size_t quota) {
    if (quota == 0) return 0;
    std::vector<Vec> pos = positions();
    const std::vector<Vec> n = vertex_normals();
    // Curvatures come from the last re-projection (flips keep vertex ids and positions);
    // refit only if none is available for the current vertex set.
    if (kappa_.size() != pos.size()) {
      std::vector<Vec> tmp = pos;
      project_all(tmp, n, false);
    }
    struct Cand {
      double pri;
      int e;
    };
    std::vector<Cand> cand;
    cand.reserve(m_.n_edges());
    for (auto e : m_.edges()) {
      const auto h = m_.halfedge_handle(e, 0);
      const int a = m_.from_vertex_handle(h).idx(), b = m_.to_vertex_handle(h).idx();
      const double l2 = (ev(m_.point(m_.from_vertex_handle(h))) - ev(m_.point(m_.to_vertex_handle(h)))).squaredNorm();
      const double k = std::max(kappa_[static_cast<std::size_t>(a)], kappa_[static_cast<std::size_t>(b)]);
      // Small floor on κ so that flat regions still refine their longest edges last.
      cand.push_back({(k + 1e-3) * l2, e.idx()});
    }
    std::stable_sort(cand.begin(), cand.end(), [](const Cand& x, const Cand& y) { return x.pri > y.pri; });
    std::vector<char> face_used(m_.n_faces(), 0);
    // Faces of the intersecting pairs the guard knows are not split: each half would intersect
    // the same faces, which adds pairs without a new crossing (*measured* on vtk_headsq: 90
    // pairs became 172 over the three split passes, more than the dual's 164; the untangling
    // resolves them at the end).
    for (const auto& pr : known_pairs_)
      for (int f : {pr.first, pr.second})
        if (f >= 0 && static_cast<std::size_t>(f) < face_used.size()) face_used[static_cast<std::size_t>(f)] = 1;
    std::vector<int> chosen;
    for (const auto& c : cand) {
      if (chosen.size() >= quota) break;
      const HalfedgeMesh::EdgeHandle e(c.e);
      const auto f0 = m_.face_handle(m_.halfedge_handle(e, 0)), f1 = m_.face_handle(m_.halfedge_handle(e, 1));
      if (face_used[static_cast<std::size_t>(f0.idx())] || face_used[static_cast<std::size_t>(f1.idx())]) continue;
      face_used[static_cast<std::size_t>(f0.idx())] = face_used[static_cast<std::size_t>(f1.idx())] = 1;
      chosen.push_back(c.e);
    }
    // New vertex: the edge midpoint projected onto the fit around it.
    std::vector<Vec> mid(chosen.size()), mid_n(chosen.size());
    std::vector<double> mid_limit(chosen.size());
    for (std::size_t q = 0; q < chosen.size(); ++q) {
      const auto h = m_.halfedge_handle(HalfedgeMesh::EdgeHandle(chosen[q]), 0);
      const int a = m_.from_vertex_handle(h).idx(), b = m_.to_vertex_handle(h).idx();
      mid[q] = 0.5 * (pos[static_cast<std::size_t>(a)] + pos[static_cast<std::size_t>(b)]);
      mid_n[q] = (n[static_cast<std::size_t>(a)] + n[static_cast<std::size_t>(b)]).normalized();
      mid_limit[q] = 0.25 * (pos[static_cast<std::size_t>(a)] - pos[static_cast<std::size_t>(b)]).norm();
    }
    const std::vector<Vec> plain_mid = mid;
    project_all(mid, mid_n, false, &mid_limit);
    for (std::size_t q = 0; q < chosen.size(); ++q) m_.split(HalfedgeMesh::EdgeHandle(chosen[q]), om(inside_caps(mid[q])));
    // Fallback positions for the guard: old vertices where they were, new ones at the plain
    // midpoint (on the split edge, so the split alone cannot create an intersection).
    std::vector<Vec> fallback = pos;
    fallback.insert(fallback.end(), plain_mid.begin(), plain_mid.end());
    if (fallback.size() == m_.n_vertices()) guard(fallback, true);
    rep_.splits += chosen.size();
    return chosen.size();
  }

  /// Chord-sag compensation (§9.5): offsets the re-projected vertices `pos` along their fitted
  /// normals so that each vertex's star deviates from the fitted surface by zero on average
  /// (area-weighted). A triangle's mean deviation from a quadratic surface is the mean of the
  /// deviations at its edge midpoints (exact for quadratics); each midpoint's is measured with
  /// the fits of the edge's two end vertices (a vertex whose fit failed stays in place). Jacobi
  /// iterations: the first offsets vertices on the surface by their star's sag, the next ones
  /// correct what neighbours that stay in place, or offsets that differ, leave. Returns the mean
  /// |offset| over the vertices.
  double chord_sag(std::vector<Vec>& pos) const {
    const std::vector<Vec> start = pos;
    const std::size_t nv = pos.size();
    std::vector<double> dev_e(m_.n_edges(), 0.0);
    std::vector<char> ok_e(m_.n_edges(), 0);
    for (int it = 0; it < p_.sag_iterations; ++it) {
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, m_.n_edges()), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t e = r.begin(); e != r.end(); ++e) {
          const auto h = m_.halfedge_handle(HalfedgeMesh::EdgeHandle(static_cast<int>(e)), 0);
          const std::size_t a = static_cast<std::size_t>(m_.from_vertex_handle(h).idx());
          const std::size_t b = static_cast<std::size_t>(m_.to_vertex_handle(h).idx());
          const Vec mid = 0.5 * (pos[a] + pos[b]);
          const double len = (pos[a] - pos[b]).norm();
          double sum = 0;
          int k = 0;
          for (std::size_t v : {a, b}) {
            if (!fits_[v].valid) continue;
            sum += (fits_[v].project(mid) - mid).dot(fits_[v].n);
            ++k;
          }
          ok_e[e] = k > 0;
          dev_e[e] = k ? std::clamp(sum / k, -0.25 * len, 0.25 * len) : 0.0;
        }
      });
      std::vector<double> num(nv, 0.0), den(nv, 0.0);
      for (auto f : m_.faces()) {
        double d = 0;
        int k = 0;
        for (auto e : m_.fe_range(f)) {
          if (!ok_e[static_cast<std::size_t>(e.idx())]) continue;
          d += dev_e[static_cast<std::size_t>(e.idx())];
          ++k;
        }
        if (!k) continue;
        auto hf = m_.halfedge_handle(f);
        const Vec& pa = pos[static_cast<std::size_t>(m_.from_vertex_handle(hf).idx())];
        const Vec& pb = pos[static_cast<std::size_t>(m_.to_vertex_handle(hf).idx())];
        const Vec& pc = pos[static_cast<std::size_t>(m_.to_vertex_handle(m_.next_halfedge_handle(hf)).idx())];
        const double area = 0.5 * (pb - pa).cross(pc - pa).norm();
        for (auto v : m_.fv_range(f)) {
          num[static_cast<std::size_t>(v.idx())] += area * d / k;
          den[static_cast<std::size_t>(v.idx())] += area;
        }
      }
      for (std::size_t i = 0; i < nv; ++i)
        if (fits_[i].valid && den[i] > 0) pos[i] += (num[i] / den[i]) * fit_normal_[i];
    }
    double s = 0;
    for (std::size_t i = 0; i < nv; ++i) s += (pos[i] - start[i]).norm();
    return nv ? s / static_cast<double>(nv) : 0.0;
  }

  /// Re-projects every vertex, then offsets it by chord_sag().
  void sag_offset() {
    std::vector<Vec> pos = positions();
    const std::vector<Vec> n = vertex_normals();
    project_all(pos, n, true, &half_mean_edges(pos));
    rep_.mean_sag_offset_mm = chord_sag(pos);
    const std::vector<Vec> before = positions();
    set_positions(pos);
    guard(before);
  }

  /// Intersection guard of the optimisation: after a move (vertex positions `before` → now),
  /// vertices of faces that take part in an intersecting pair that did not exist before go back
  /// to `before`, until no new pair is left. The optimisation so never adds self-intersections
  /// to the dual it starts from (*measured* on vtk_headsq: 159 in the dual became 692 unguarded).
  /// `faces_changed`: connectivity changed since the last test (splits), compare counts only.
  void guard(const std::vector<Vec>& before, bool faces_changed = false) {
    if (!guard_on_) return;
    std::vector<std::pair<int, int>> now;
    std::vector<std::uint8_t> changed;  // faces moved by the last reverts
    for (int it = 0; it < 50; ++it) {
      // After the first test only the reverted vertices have moved: re-test around them.
      now = it == 0 ? intersecting_pairs() : intersecting_pairs(now, changed);
      ++rep_.guard_tests;
      changed.assign(m_.n_faces(), 0);
      std::size_t reverted = 0;
      for (const auto& pr : now) {
        if (!faces_changed && std::binary_search(known_pairs_.begin(), known_pairs_.end(), pr)) continue;
        for (int f : {pr.first, pr.second})
          for (auto v : m_.fv_range(HalfedgeMesh::FaceHandle(f))) {
            const std::size_t i = static_cast<std::size_t>(v.idx());
            if (i < before.size() && ev(m_.point(v)) != before[i]) {
              m_.set_point(v, om(before[i]));
              ++reverted;
              for (auto g : m_.vf_range(v)) changed[static_cast<std::size_t>(g.idx())] = 1;
            }
          }
      }
      rep_.guard_reverts += reverted;
      if (reverted == 0) {
        known_pairs_ = std::move(now);
        return;
      }
      faces_changed = false;
    }
  }

  /// Intersecting face pairs of the current mesh (sorted): a whole test; keeps its index list in tm_.
  std::vector<std::pair<int, int>> intersecting_pairs() {
    Stopwatch sw;
    check::SelfIntersectionParams sip = pair_params();
    sip.max_examples = std::numeric_limits<std::size_t>::max() / 2;
    tm_ = to_triangle_mesh(m_);
    const check::SelfIntersectionReport si = check::find_self_intersections(tm_, sip);
    std::vector<std::pair<int, int>> pairs;
    auto take = [&](const check::Finding& found) {
      for (const auto& loc : found.examples)
        pairs.push_back({std::min(loc.faces[0], loc.faces[1]), std::max(loc.faces[0], loc.faces[1])});
    };
    take(si.intersecting_pairs);
    if (p_.untangle_near) {
      take(si.near_folds);
      take(si.near_contacts);
    }
    std::sort(pairs.begin(), pairs.end());
    rep_.whole_test_seconds += sw.seconds();
    return pairs;
  }

  /// The same, from the pairs `last` of the last test when only the faces with changed[f] != 0
  /// have moved or been flipped since (no face added or removed): the pairs of the other faces
  /// are kept, those of the changed ones re-tested (check::intersecting_pairs_near_local(), at a
  /// cost in proportion to the changed faces and their neighbourhood). Exact: the same pairs.
  std::vector<std::pair<int, int>> intersecting_pairs(const std::vector<std::pair<int, int>>& last,
                                                      const std::vector<std::uint8_t>& changed) {
    ++rep_.local_intersection_tests;
    Stopwatch sw;
    update_index_list(changed);
    std::vector<std::pair<int, int>> pairs;
    for (const auto& pr : last)
      if (!changed[static_cast<std::size_t>(pr.first)] && !changed[static_cast<std::size_t>(pr.second)]) pairs.push_back(pr);
    for (const auto& pr : check::intersecting_pairs_near_local(tm_, changed, pair_params())) pairs.push_back({pr[0], pr[1]});
    std::sort(pairs.begin(), pairs.end());
    rep_.local_test_seconds += sw.seconds();
    return pairs;
  }

  /// Brings tm_ (the index list of the last test) up to the halfedge mesh when only the faces
  /// with changed[f] != 0 were flipped: what to_triangle_mesh(m_) gives, without rebuilding it.
  /// The optimiser deletes nothing, so vertex and face indices are those of m_. Every position
  /// is copied (a move can reach a vertex of an unflagged face: inside_caps() in set_positions());
  /// the corners of the changed faces are read again (a flip changes only its two faces, and
  /// their first halfedge, where fv_range() starts).
  void update_index_list(const std::vector<std::uint8_t>& changed) {
    if (tm_.vertices.size() != m_.n_vertices() || tm_.triangles.size() != m_.n_faces()) {
      tm_ = to_triangle_mesh(m_);
      return;
    }
    for (auto v : m_.vertices()) {
      const auto& p = m_.point(v);
      tm_.vertices[static_cast<std::size_t>(v.idx())] = Eigen::Vector3d(p[0], p[1], p[2]);
    }
    for (std::size_t f = 0; f < changed.size(); ++f) {
      if (!changed[f]) continue;
      auto& t = tm_.triangles[f];
      int c = 0;
      for (auto v : m_.fv_range(HalfedgeMesh::FaceHandle(static_cast<int>(f))))
        if (c < 3) t[static_cast<std::size_t>(c++)] = v.idx();
    }
  }

  /// What counts as an intersecting pair for the guard and the untangling: the crossings, and
  /// with untangle_near the near folds and near contacts of check's defaults too.
  check::SelfIntersectionParams pair_params() const {
    check::SelfIntersectionParams sip;
    if (!p_.untangle_near) {
      sip.near_fold_deg = 0;
      sip.near_contact_mm = sip.near_contact_rel = 0;
    }
    return sip;
  }

  /// Starts the guard from the current mesh's intersecting pairs.
  void start_guard() {
    guard_on_ = true;
    known_pairs_ = intersecting_pairs();
    rep_.self_intersections_dual = known_pairs_.size();
  }

  /// Flips the longest edge of near-degenerate faces (ρ < sliver_rr) when both new faces keep
  /// the orientation and the smaller ρ of the pair grows. Valences stay >= 3. Returns flips.
  /// `changed` (when given, one flag per face) gets the two faces of every flipped edge.
  std::size_t sliver_flips(double sliver_rr, std::vector<std::uint8_t>* changed = nullptr) {
    std::size_t done = 0;
    for (int pass = 0; pass < 5; ++pass) {
      std::size_t this_pass = 0;
      for (auto f : m_.faces()) {
        const auto h0 = m_.halfedge_handle(f);
        const auto h1 = m_.next_halfedge_handle(h0), h2 = m_.next_halfedge_handle(h1);
        const Vec a = ev(m_.point(m_.from_vertex_handle(h0))), b = ev(m_.point(m_.to_vertex_handle(h0))),
                  c = ev(m_.point(m_.to_vertex_handle(h1)));
        if (check::radius_ratio(a, b, c) >= sliver_rr) continue;
        // Longest edge of f.
        HalfedgeMesh::HalfedgeHandle hl = h0;
        double best = (b - a).squaredNorm();
        if ((c - b).squaredNorm() > best) { best = (c - b).squaredNorm(); hl = h1; }
        if ((a - c).squaredNorm() > best) { hl = h2; }
        const auto e = m_.edge_handle(hl);
        if (!m_.is_flip_ok(e)) continue;
        const auto g0 = m_.halfedge_handle(e, 0), g1 = m_.halfedge_handle(e, 1);
        const auto vi = m_.from_vertex_handle(g0), vj = m_.to_vertex_handle(g0);
        const auto vk = m_.to_vertex_handle(m_.next_halfedge_handle(g0));
        const auto vl = m_.to_vertex_handle(m_.next_halfedge_handle(g1));
        if (m_.valence(vi) <= 3 || m_.valence(vj) <= 3) continue;
        const Vec pi = ev(m_.point(vi)), pj = ev(m_.point(vj)), pk = ev(m_.point(vk)), pl = ev(m_.point(vl));
        const double before = std::min(check::radius_ratio(pi, pj, pk), check::radius_ratio(pj, pi, pl));
        const double after = std::min(check::radius_ratio(pk, pi, pl), check::radius_ratio(pl, pj, pk));
        if (!(after > before)) continue;
        const Vec n0 = (pj - pi).cross(pk - pi), n1 = (pi - pj).cross(pl - pj);
        const Vec ref = n0.norm() > n1.norm() ? n0 : n1;
        const Vec na = (pi - pk).cross(pl - pk), nb = (pj - pl).cross(pk - pl);
        if (na.dot(ref) <= 0 || nb.dot(ref) <= 0 || na.dot(nb) <= 0) continue;
        if (changed)
          for (auto g : {m_.face_handle(g0), m_.face_handle(g1)}) (*changed)[static_cast<std::size_t>(g.idx())] = 1;
        m_.flip(e);
        ++this_pass;
      }
      done += this_pass;
      if (this_pass == 0) break;
    }
    return done;
  }

  /// Final untangling (§9.4 second bullet, §10): the exact test of src/check finds the
  /// intersecting pairs; the vertices of those faces and their 1-rings move halfway to their
  /// 1-ring centroid. Slivers are flipped first. Stops on a clean mesh, after untangle_rounds, or
  /// when untangle_patience rounds have not lowered the fewest pairs seen.
  /// (*Measured* on headsq: an extra outward push along the normals, meant to separate crossing
  /// sheets of thin plates, made it diverge: narrow gaps between bones close instead.)
  void untangle() {
    std::vector<std::pair<int, int>> pairs;
    std::vector<std::uint8_t> changed(m_.n_faces(), 0);  // faces moved or flipped since the last test
    std::size_t fewest = std::numeric_limits<std::size_t>::max();
    int fewest_round = 0;
    if (p_.cap_flip_radius_ratio > 0) rep_.cap_flips = sliver_flips(p_.cap_flip_radius_ratio, &changed);
    for (int round = 0; round <= p_.untangle_rounds; ++round) {
      rep_.sliver_flips += sliver_flips(0.05, &changed);
      // From the second round on, only the smoothed 1-rings and the flips have changed.
      pairs = round == 0 ? intersecting_pairs() : intersecting_pairs(pairs, changed);
      if (round == 0) rep_.self_intersections_found = pairs.size();
      rep_.self_intersections_left = pairs.size();
      if (pairs.size() < fewest) {
        fewest = pairs.size();
        fewest_round = round;
      }
      if (pairs.empty() || round == p_.untangle_rounds || round - fewest_round >= p_.untangle_patience) break;
      ++rep_.untangle_rounds;
      changed.assign(m_.n_faces(), 0);
      std::vector<char> core(m_.n_vertices(), 0);
      for (const auto& pr : pairs)
        for (int f : {pr.first, pr.second})
          for (auto v : m_.fv_range(HalfedgeMesh::FaceHandle(f))) core[static_cast<std::size_t>(v.idx())] = 1;
      // One ring around the offending faces (measured on headsq: growing the region or taking
      // full steps collapses thin parts and leaves more pairs).
      std::vector<char> sel = core;
      for (auto v : m_.vertices())
        if (core[static_cast<std::size_t>(v.idx())])
          for (auto w : m_.vv_range(v)) sel[static_cast<std::size_t>(w.idx())] = 1;
      const std::vector<Vec> old = positions();
      std::vector<Vec> next = old;
      for (auto v : m_.vertices()) {
        const std::size_t i = static_cast<std::size_t>(v.idx());
        if (!sel[i]) continue;
        Vec c = Vec::Zero();
        int k = 0;
        for (auto w : m_.vv_range(v)) {
          c += old[static_cast<std::size_t>(w.idx())];
          ++k;
        }
        if (k) next[i] = 0.5 * old[i] + 0.5 * (c / k);
        if (next[i] != old[i])
          for (auto g : m_.vf_range(v)) changed[static_cast<std::size_t>(g.idx())] = 1;
      }
      set_positions(next);
    }
    tm_ = TriangleMesh{};  // no test follows: free the index list before the caller's conversion
  }

 private:
  const detail::CoverSolver& solver_;
  HalfedgeMesh& m_;
  const OptimizeParams& p_;
  OptimizeReport& rep_;
  std::vector<double> kappa_, limit_;
  std::vector<char> off_data_;  ///< per vertex, last re-projection: no cloud point near it (off_data_spacings)
  bool guard_on_ = false;
  std::vector<std::pair<int, int>> known_pairs_;  ///< intersecting face pairs at the last guard test
  TriangleMesh tm_;  ///< index list of m_ at the last intersection test (update_index_list())
  std::vector<Vec> fit_normal_;
  double z_lo_ = -std::numeric_limits<double>::infinity();  ///< lower cap plane (inside_caps())
  double z_hi_ = std::numeric_limits<double>::infinity();   ///< upper cap plane
  std::vector<detail::LocalFit> fits_;  ///< the last re-projection's fit per vertex (valid = false when it failed)
};

}  // namespace

OptimizeResult detail::run_optimize(const detail::CoverSolver& solver, const TriangleMesh& mesh,
                                    std::size_t carrier_triangles, const OptimizeParams& params) {
  params.validate();
  Stopwatch sw;
  OptimizeResult res;
  OptimizeReport& rep = res.report;
  rep.triangles_in = mesh.triangles.size();
  rep.triangle_budget = static_cast<std::size_t>(params.triangle_budget_rel * static_cast<double>(carrier_triangles));
  HalfedgeMesh hm = to_halfedge(mesh);
  Optimiser opt(solver, hm, params, rep);
  if (params.intersection_guard) opt.start_guard();
  for (int r = 0; r < params.rounds_before_split; ++r, ++rep.rounds) {
    opt.flips();
    opt.relax();
  }
  for (int pass = 0; pass < params.split_passes; ++pass) {
    const std::size_t nf = hm.n_faces();
    if (nf + 2 > rep.triangle_budget) break;
    const std::size_t remaining_splits = (rep.triangle_budget - nf) / 2;
    const std::size_t quota = remaining_splits / static_cast<std::size_t>(params.split_passes - pass);
    if (opt.split(quota) == 0) break;
    opt.flips();
    opt.relax();
  }
  for (int r = 0; r < params.rounds_after_split; ++r, ++rep.rounds) {
    opt.flips();
    opt.relax();
  }
  if (params.chord_sag_offset) opt.sag_offset();
  opt.untangle();
  res.mesh = to_triangle_mesh(hm);
  rep.triangles_out = res.mesh.triangles.size();
  rep.seconds = sw.seconds();
  return res;
}

OptimizeResult optimize_surface(const TriangleMesh& mesh, const PointCloud& cloud, std::size_t carrier_triangles,
                                const OptimizeParams& params, const CoverParams& cover) {
  params.validate();
  cover.validate();
  if (cloud.size() == 0 || !cloud.has_normals())
    throw InvalidInput("optimize_surface: the point cloud is empty or has no normals");
  const detail::CoverSolver solver(cloud, cover);
  return detail::run_optimize(solver, mesh, carrier_triangles, params);
}

nlohmann::json to_json(const OptimizeReport& r) {
  return nlohmann::json{{"triangles_in", r.triangles_in},
                        {"triangles_out", r.triangles_out},
                        {"triangle_budget", r.triangle_budget},
                        {"flips", r.flips},
                        {"splits", r.splits},
                        {"rounds", r.rounds},
                        {"projection_failures", r.projection_failures},
                        {"mean_projection_mm", r.mean_projection_mm},
                        {"mean_sag_offset_mm", r.mean_sag_offset_mm},
                        {"self_intersections_found", r.self_intersections_found},
                        {"self_intersections_left", r.self_intersections_left},
                        {"untangle_rounds", r.untangle_rounds},
                        {"sliver_flips", r.sliver_flips},
                        {"cap_flips", r.cap_flips},
                        {"off_data_vertices", r.off_data_vertices},
                        {"self_intersections_dual", r.self_intersections_dual},
                        {"guard_tests", r.guard_tests},
                        {"guard_reverts", r.guard_reverts},
                        {"local_intersection_tests", r.local_intersection_tests},
                        {"whole_test_seconds", r.whole_test_seconds},
                        {"local_test_seconds", r.local_test_seconds},
                        {"seconds", r.seconds}};
}

}  // namespace ctmesh::surface
