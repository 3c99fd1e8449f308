// check_mesh() runs topology() first (it decides which faces are usable), then per-face
// measures in parallel, shell nesting by ray parity, and the self-intersection test.
#include "check/check_mesh.h"

#include "check/aabb_tree.h"
#include "check/predicates.h"
#include "core/errors.h"
#include "core/timer.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

namespace ctmesh::check {

void CheckParams::validate() const {
  auto bad = [](const std::string& field, double v, const std::string& range) {
    throw InvalidParameter("CheckParams::" + field + " must be " + range + ", got " + std::to_string(v));
  };
  if (!(near_fold_deg >= 0 && near_fold_deg <= 90)) bad("near_fold_deg", near_fold_deg, "in [0, 90]");
  if (!(near_contact_mm >= 0 && std::isfinite(near_contact_mm))) bad("near_contact_mm", near_contact_mm, ">= 0");
  if (!(near_contact_rel >= 0 && near_contact_rel <= 0.01)) bad("near_contact_rel", near_contact_rel, "in [0, 0.01]");
  if (!(degenerate_radius_ratio >= 0 && degenerate_radius_ratio < 1))
    bad("degenerate_radius_ratio", degenerate_radius_ratio, "in [0, 1)");
  if (!(degenerate_area_mm2 >= 0 && std::isfinite(degenerate_area_mm2)))
    bad("degenerate_area_mm2", degenerate_area_mm2, ">= 0");
  if (!(degenerate_min_angle_deg >= 0 && degenerate_min_angle_deg <= 30))
    bad("degenerate_min_angle_deg", degenerate_min_angle_deg, "in [0, 30]");
  if (!(tiny_shell_volume_mm3 >= 0 && std::isfinite(tiny_shell_volume_mm3)))
    bad("tiny_shell_volume_mm3", tiny_shell_volume_mm3, ">= 0");
  if (!(tiny_shell_fraction >= 0 && tiny_shell_fraction < 1)) bad("tiny_shell_fraction", tiny_shell_fraction, "in [0, 1)");
  if (radius_ratio_bins < 1 || radius_ratio_bins > 1000) bad("radius_ratio_bins", radius_ratio_bins, "in [1, 1000]");
}

namespace {

struct FaceMeasure {
  double rho, area, min_angle, edge_sum, edge_min, edge_max;
};

// Möller–Trumbore ray/triangle crossing for the nesting parity (t > 0). Floating point: the
// ray direction is irrational-looking so that grazing an edge or vertex is unlikely.
bool ray_crosses(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& a,
                 const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a, p = d.cross(e2);
  const double det = e1.dot(p);
  if (det == 0.0) return false;
  const double inv = 1.0 / det;
  const Eigen::Vector3d s = o - a;
  const double u = s.dot(p) * inv;
  if (u < 0.0 || u > 1.0) return false;
  const Eigen::Vector3d q = s.cross(e1);
  const double v = d.dot(q) * inv;
  if (v < 0.0 || u + v > 1.0) return false;
  return e2.dot(q) * inv > 0.0;
}

}  // namespace

CheckReport check_mesh(const TriangleMesh& mesh, const CheckParams& params) {
  params.validate();
  Stopwatch watch;
  CheckReport rep;
  const std::size_t kmax = params.max_examples;
  const int nv = static_cast<int>(mesh.vertices.size());
  const int nf = static_cast<int>(mesh.triangles.size());

  std::vector<std::uint8_t> kept;
  TopologyParams tp;
  tp.max_examples = kmax;
  rep.topology = detail::topology(mesh, tp, &kept);
  const auto& comp = rep.topology.components.face_component;
  const int ncomp = rep.topology.components.count;

  // Vertices: finiteness and exact duplicates.
  std::vector<std::uint8_t> finite(nv);
  for (int v = 0; v < nv; ++v) {
    finite[v] = mesh.vertices[v].allFinite();
    if (!finite[v]) rep.non_finite_vertices.add(Location{{-1, -1}, {v, -1}, mesh.vertices[v]}, kmax);
  }
  const std::vector<int> canonical = detail::canonical_vertices(mesh);
  for (int v = 0; v < nv; ++v)
    if (canonical[v] != v) rep.duplicate_vertices.add(Location{{-1, -1}, {v, canonical[v]}, mesh.vertices[v]}, kmax);
  rep.bbox = bounding_box(mesh);

  // Faces: measurable = kept (valid, not duplicate) with finite vertices.
  std::vector<std::uint8_t> measurable(nf, 0);
  for (int f = 0; f < nf; ++f)
    if (kept[f]) {
      const auto& t = mesh.triangles[f];
      measurable[f] = finite[t[0]] && finite[t[1]] && finite[t[2]];
    }
  std::vector<FaceMeasure> m(nf);
  const Eigen::Vector3d origin = rep.bbox.centre_mm();
  std::vector<double> volume_term(nf, 0.0);
  tbb::parallel_for(tbb::blocked_range<int>(0, nf, 8192), [&](const tbb::blocked_range<int>& r) {
    for (int f = r.begin(); f < r.end(); ++f) {
      if (!measurable[f]) continue;
      const auto& t = mesh.triangles[f];
      const auto &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
      const double la = (b - c).norm(), lb = (c - a).norm(), lc = (a - b).norm();
      m[f] = {radius_ratio(a, b, c), triangle_area(a, b, c), min_angle_deg(a, b, c), la + lb + lc,
              std::min({la, lb, lc}), std::max({la, lb, lc})};
      volume_term[f] = signed_volume_term_mm3(a, b, c, origin);
    }
  });

  QualityStats& q = rep.quality;
  q.radius_ratio_histogram.assign(params.radius_ratio_bins, 0);
  std::vector<double> rhos;
  rhos.reserve(nf);
  double rho_sum = 0, edge_sum = 0;
  std::size_t ge09 = 0, lt03 = 0;
  q.radius_ratio_min = q.min_angle_deg = q.edge_min_mm = q.area_min_mm2 = std::numeric_limits<double>::infinity();
  for (int f = 0; f < nf; ++f) {
    if (!measurable[f]) continue;
    const FaceMeasure& x = m[f];
    rhos.push_back(x.rho);
    rho_sum += x.rho;
    edge_sum += x.edge_sum;
    if (x.rho < q.radius_ratio_min) {
      q.radius_ratio_min = x.rho;
      q.worst_face = f;
    }
    if (x.min_angle < q.min_angle_deg) {
      q.min_angle_deg = x.min_angle;
      q.min_angle_face = f;
    }
    q.edge_min_mm = std::min(q.edge_min_mm, x.edge_min);
    q.edge_max_mm = std::max(q.edge_max_mm, x.edge_max);
    q.area_min_mm2 = std::min(q.area_min_mm2, x.area);
    if (x.rho >= 0.9) ++ge09;
    if (x.rho < 0.3) ++lt03;
    const int bin = std::min(params.radius_ratio_bins - 1, static_cast<int>(x.rho * params.radius_ratio_bins));
    ++q.radius_ratio_histogram[bin];
    rep.area_mm2 += x.area;
    rep.volume_mm3 += volume_term[f];
    if (x.rho < params.degenerate_radius_ratio || x.area < params.degenerate_area_mm2 ||
        x.min_angle < params.degenerate_min_angle_deg) {
      const auto& t = mesh.triangles[f];
      rep.degenerate_faces.add(
          Location{{f, -1}, {-1, -1}, (mesh.vertices[t[0]] + mesh.vertices[t[1]] + mesh.vertices[t[2]]) / 3.0}, kmax);
    }
  }
  auto centroid = [&mesh](int f) {
    const auto& t = mesh.triangles[f];
    return Eigen::Vector3d((mesh.vertices[t[0]] + mesh.vertices[t[1]] + mesh.vertices[t[2]]) / 3.0);
  };
  if (q.worst_face >= 0) q.worst_face_position_mm = centroid(q.worst_face);
  if (q.min_angle_face >= 0) q.min_angle_position_mm = centroid(q.min_angle_face);
  q.faces = rhos.size();
  if (q.faces == 0) {
    q.radius_ratio_min = q.min_angle_deg = q.edge_min_mm = q.area_min_mm2 = 0.0;
    q.edge_max_mm = 0.0;
  } else {
    const double n = static_cast<double>(q.faces);
    q.radius_ratio_mean = rho_sum / n;
    q.edge_mean_mm = edge_sum / (3.0 * n);
    q.share_radius_ratio_ge_0_9 = ge09 / n;
    q.share_radius_ratio_lt_0_3 = lt03 / n;
    // Nearest-rank percentiles.
    const std::size_t i5 = static_cast<std::size_t>(std::ceil(0.05 * n)) - 1, i50 = static_cast<std::size_t>(std::ceil(0.5 * n)) - 1;
    std::nth_element(rhos.begin(), rhos.begin() + i5, rhos.end());
    q.radius_ratio_p5 = rhos[i5];
    std::nth_element(rhos.begin(), rhos.begin() + i50, rhos.end());
    q.radius_ratio_median = rhos[i50];
  }

  // Shells: nesting depth by ray parity against the other closed components, then the sign
  // rule, then tiny shells.
  std::vector<std::uint8_t> closed_comp(ncomp, 0);
  for (int c = 0; c < ncomp; ++c) {
    const auto& ci = rep.topology.component_info[c];
    closed_comp[c] = ci.faces > 0 && ci.closed() && ci.non_manifold_edges == 0 && ci.oriented();
  }
  rep.nesting_depth.assign(ncomp, -1);
  {
    std::vector<std::uint8_t> in_closed(nf, 0);
    int closed_count = 0;
    for (int c = 0; c < ncomp; ++c) closed_count += closed_comp[c];
    for (int f = 0; f < nf; ++f) in_closed[f] = measurable[f] && closed_comp[comp[f]];
    if (closed_count > 1) {
      // Per component, the faces at its six extreme vertices (min/max x, y, z). The nesting
      // depth is the smallest ray parity count over them: every point of a nested shell has
      // the same depth, while a shell that only overlaps another has extreme points outside it.
      std::vector<std::array<int, 6>> extreme_face(ncomp);
      std::vector<std::array<double, 6>> extreme_value(ncomp);
      for (int c = 0; c < ncomp; ++c) {
        extreme_face[c].fill(-1);
        extreme_value[c].fill(-std::numeric_limits<double>::infinity());
      }
      for (int f = 0; f < nf; ++f) {
        if (!in_closed[f]) continue;
        const int c = comp[f];
        for (int v : mesh.triangles[f])
          for (int k = 0; k < 6; ++k) {
            const double val = (k % 2 ? -1.0 : 1.0) * mesh.vertices[v][k / 2];
            if (val > extreme_value[c][k]) {
              extreme_value[c][k] = val;
              extreme_face[c][k] = f;
            }
          }
      }
      const detail::AabbTree tree(mesh, in_closed);
      // Directions roughly along the extreme's axis, with irrational-looking tilts so that
      // grazing an edge or a vertex is unlikely.
      const Eigen::Vector3d tilt(0.0123456789, 0.0098765432, 0.0111111317);
      tbb::parallel_for(0, ncomp, [&](int c) {
        if (!closed_comp[c]) return;
        int depth = -1;
        for (int k = 0; k < 6; ++k) {
          const int f0 = extreme_face[c][k];
          if (f0 < 0) continue;
          Eigen::Vector3d dir = tilt;
          dir[k / 2] = k % 2 ? -1.0 : 1.0;
          dir.normalize();
          const auto& t0 = mesh.triangles[f0];
          // A face centroid: never a vertex shared with a shell that touches this one.
          const Eigen::Vector3d o = (mesh.vertices[t0[0]] + mesh.vertices[t0[1]] + mesh.vertices[t0[2]]) / 3.0;
          int crossings = 0;
          tree.ray(o, dir, [&](int g) {
            if (comp[g] == c) return;
            const auto& s = mesh.triangles[g];
            crossings += ray_crosses(o, dir, mesh.vertices[s[0]], mesh.vertices[s[1]], mesh.vertices[s[2]]);
          });
          if (depth < 0 || crossings < depth) depth = crossings;
        }
        rep.nesting_depth[c] = depth;
      });
    } else {
      for (int c = 0; c < ncomp; ++c)
        if (closed_comp[c]) rep.nesting_depth[c] = 0;
    }
  }
  double largest = 0;
  int largest_c = -1;
  for (int c = 0; c < ncomp; ++c) {
    const auto& ci = rep.topology.component_info[c];
    if (ci.faces == 0) continue;
    if (largest_c < 0 || std::fabs(ci.signed_volume_mm3) > largest) {
      largest = std::fabs(ci.signed_volume_mm3);
      largest_c = c;
    }
  }
  const double tiny = std::max(params.tiny_shell_volume_mm3, params.tiny_shell_fraction * largest);
  for (int c = 0; c < ncomp; ++c) {
    const auto& ci = rep.topology.component_info[c];
    if (ci.faces == 0) continue;
    const int f0 = ci.first_face;
    const auto& t = mesh.triangles[f0];
    const Location where{{f0, -1}, {t[0], -1}, mesh.vertices[t[0]]};
    if (rep.nesting_depth[c] >= 0) {
      const bool cavity = rep.nesting_depth[c] % 2 == 1;
      if ((!cavity && ci.signed_volume_mm3 < 0) || (cavity && ci.signed_volume_mm3 > 0)) rep.inward_shells.add(where, kmax);
    }
    if (c != largest_c && !(std::fabs(ci.signed_volume_mm3) >= tiny)) rep.tiny_shells.add(where, kmax);
  }

  // Self-intersections on measurable, non-collinear faces (degenerate ones are reported above;
  // exactly collinear ones would break the predicates' contract).
  if (params.self_intersections) {
    std::vector<std::uint8_t> use(nf, 0);
    tbb::parallel_for(tbb::blocked_range<int>(0, nf, 8192), [&](const tbb::blocked_range<int>& r) {
      for (int f = r.begin(); f < r.end(); ++f) {
        if (!measurable[f]) continue;
        const auto& t = mesh.triangles[f];
        const auto &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
        use[f] = !(canonical[t[0]] == canonical[t[1]] || canonical[t[1]] == canonical[t[2]] ||
                   canonical[t[0]] == canonical[t[2]]) &&
                 !(m[f].rho == 0.0 && collinear(a, b, c));
      }
    });
    SelfIntersectionParams sp;
    sp.near_fold_deg = params.near_fold_deg;
    sp.near_contact_mm = params.near_contact_mm;
    sp.near_contact_rel = params.near_contact_rel;
    sp.max_examples = kmax;
    rep.self_intersections = detail::find_self_intersections(mesh, use, canonical, sp);
    rep.self_intersections_checked = true;
  }
  rep.seconds = watch.seconds();
  return rep;
}

}  // namespace ctmesh::check
