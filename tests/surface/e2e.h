#pragma once
/// \file e2e.h
/// The chain phantom → threshold mask → contour points → normals → bilateral →
/// marching-cubes carrier → reconstruct_surface(), and measures against the analytic truth.

#include "check/measures.h"
#include "core/timer.h"
#include "mc/marching_cubes.h"
#include "phantom/phantom.h"
#include "pointcloud/bilateral.h"
#include "pointcloud/blur.h"
#include "pointcloud/contours.h"
#include "pointcloud/normals.h"
#include "surface/reconstruct_surface.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <vector>
#include <functional>
#include <array>
#include <cmath>
#include <map>
#include <sstream>
#include <string>

namespace ctmesh::surface::test {

struct E2eRun {
  phantom::PhantomResult ph;
  TriangleMesh carrier;
  PointCloud raw;       ///< contour/gap/cap points with estimated normals, before the bilateral filter
  PointCloud filtered;
  SurfaceResult result;
  double seconds_points = 0, seconds_mc = 0, seconds_surface = 0;
};

inline E2eRun run_e2e(const phantom::PhantomParams& pp, const SurfaceParams& sp = {}) {
  E2eRun r;
  r.ph = phantom::make_phantom(pp);
  const Volume& vol = r.ph.volume;
  const double iso = 0.5 * (pp.bone_hu + pp.tissue_hu);
  Stopwatch sw;
  Mask mask;
  mask.grid = vol.grid;
  mask.labels.resize(vol.values.size());
  for (std::size_t i = 0; i < vol.values.size(); ++i) mask.labels[i] = vol.values[i] > iso ? 1 : 0;
  pointcloud::ContourParams cp;
  cp.iso_value = iso;
  const pointcloud::ContourResult contours = pointcloud::extract_points(vol, mask, nullptr, cp);
  const pointcloud::OrientationField field{&vol.grid, &vol.values, false};
  const pointcloud::NormalResult normals = pointcloud::estimate_normals(contours.cloud, &field);
  r.raw = normals.cloud;
  r.filtered = pointcloud::bilateral_filter(normals.cloud, &field).cloud;
  // Stage F2 as pipeline::reconstruct() runs it by default: the slice profile (a box of the
  // slice thickness) and the PSF when the phantom has one.
  pointcloud::BlurParams bp;
  bp.psf_sigma_mm = pp.psf_sigma_mm;
  r.filtered = pointcloud::compensate_blur(r.filtered, pointcloud::blur_params_for_grid(bp, vol.grid, true)).cloud;
  r.seconds_points = sw.seconds();
  sw.restart();
  mc::McParams mp;
  mp.threshold = iso;
  r.carrier = mc::marching_cubes(vol, mp).mesh;
  r.seconds_mc = sw.seconds();
  sw.restart();
  r.result = reconstruct_surface(r.filtered, r.carrier, sp);
  r.seconds_surface = sw.seconds();
  return r;
}

/// Distances, normals and shape of a mesh against an analytic surface, in the surface's frame.
struct SurfaceStats {
  double dist_mean = 0, dist_rms = 0, dist_max = 0;  ///< |sd| over vertices and face centroids, mm
  double normal_rms_deg = 0;       ///< per face (each face counts once: small faces weigh as much as large ones)
  double normal_rms_area_deg = 0;  ///< area-weighted, as `ctmesh compare --truth` measures it
  double volume = 0, area = 0;     ///< mm³, mm²
  double rr_mean = 0, rr_min = 1, rr_above_08 = 0;
  std::string str() const {
    std::ostringstream s;
    s << "dist mean " << dist_mean << " rms " << dist_rms << " max " << dist_max << " | normal rms " << normal_rms_deg
      << " deg (area-weighted " << normal_rms_area_deg << ") | V " << volume << " A " << area << " | rr mean " << rr_mean
      << " min " << rr_min << " >0.8 " << rr_above_08;
    return s.str();
  }
};

/// `p`: the vertex positions in the frame of `sd` (signed distance, mm) and `normal` (unit outward
/// normal of the closest surface point); `orientation` -1 flips the faces (a left-handed grid).
inline SurfaceStats surface_stats(const std::vector<Eigen::Vector3d>& p, const std::vector<std::array<int, 3>>& triangles,
                                  const std::function<double(const Eigen::Vector3d&)>& sd,
                                  const std::function<Eigen::Vector3d(const Eigen::Vector3d&)>& normal,
                                  double orientation = 1.0) {
  SurfaceStats q;
  double s = 0, s2 = 0, n2 = 0, n2a = 0;
  std::size_t n = 0, good = 0;
  auto add = [&](const Eigen::Vector3d& x) {
    const double d = std::abs(sd(x));
    s += d;
    s2 += d * d;
    q.dist_max = std::max(q.dist_max, d);
    ++n;
  };
  for (const auto& x : p) add(x);
  for (const auto& f : triangles) {
    const Eigen::Vector3d &a = p[static_cast<std::size_t>(f[0])], &b = p[static_cast<std::size_t>(f[1])],
                          &c = p[static_cast<std::size_t>(f[2])];
    const Eigen::Vector3d cen = (a + b + c) / 3.0;
    add(cen);
    const Eigen::Vector3d nf = orientation * (b - a).cross(c - a);
    q.area += 0.5 * nf.norm();
    q.volume += orientation * a.dot(b.cross(c)) / 6.0;
    const double ang = std::acos(std::clamp(nf.normalized().dot(normal(cen)), -1.0, 1.0)) * 180 / 3.14159265358979323846;
    n2 += ang * ang;
    n2a += 0.5 * nf.norm() * ang * ang;
    const double rr = check::radius_ratio(a, b, c);
    q.rr_mean += rr;
    q.rr_min = std::min(q.rr_min, rr);
    good += rr > 0.8 ? 1 : 0;
  }
  const double nf = static_cast<double>(std::max<std::size_t>(triangles.size(), 1));
  q.dist_mean = s / static_cast<double>(std::max<std::size_t>(n, 1));
  q.dist_rms = std::sqrt(s2 / static_cast<double>(std::max<std::size_t>(n, 1)));
  q.normal_rms_deg = std::sqrt(n2 / nf);
  q.normal_rms_area_deg = q.area > 0 ? std::sqrt(n2a / q.area) : 0.0;
  q.rr_mean /= nf;
  q.rr_above_08 = static_cast<double>(good) / nf;
  return q;
}

struct TruthQuality {
  bool closed_oriented = false;
  long euler = 0;
  int genus = -1;
  double dist_mean = 0, dist_rms = 0, dist_max = 0;  ///< vertices and face centroids, mm
  double normal_rms_deg = 0;       ///< per face (each face counts once: small faces weigh as much as large ones)
  double normal_rms_area_deg = 0;  ///< area-weighted, as `ctmesh compare --truth` measures it
  double volume_err = 0, area_err = 0;  ///< relative; NaN when no reference
  double rr_mean = 0, rr_min = 1, rr_above_08 = 0;
  std::size_t triangles = 0;
  std::string str() const {
    std::ostringstream s;
    s << "closed " << closed_oriented << " genus " << genus << " | dist mean " << dist_mean << " rms " << dist_rms
      << " max " << dist_max << " | normal " << normal_rms_deg << " deg (area-weighted " << normal_rms_area_deg << ") | dV " << 100 * volume_err << " % dA "
      << 100 * area_err << " % | rr " << rr_mean << " min " << rr_min << " >0.8 " << rr_above_08 << " | tris "
      << triangles;
    return s.str();
  }
};

/// Measures a grid-frame mesh against the posed analytic shape (LPS = grid.to_lps).
inline TruthQuality truth_quality(const TriangleMesh& m, const Grid& grid, const phantom::Shape& shape,
                                  double ref_volume_mm3, double ref_area_mm2) {
  TruthQuality q;
  q.triangles = m.triangles.size();
  std::map<std::pair<int, int>, int> directed;
  for (const auto& f : m.triangles)
    for (int k = 0; k < 3; ++k) ++directed[{f[static_cast<std::size_t>(k)], f[static_cast<std::size_t>((k + 1) % 3)]}];
  bool ok = !m.triangles.empty();
  for (const auto& kv : directed) {
    auto it = directed.find({kv.first.second, kv.first.first});
    ok = ok && kv.second == 1 && it != directed.end() && it->second == 1;
  }
  q.closed_oriented = ok;
  q.euler = static_cast<long>(m.vertices.size()) - static_cast<long>(directed.size() / 2) +
            static_cast<long>(m.triangles.size());
  q.genus = ok ? static_cast<int>((2 - q.euler) / 2) : -1;
  const double sgn = grid.axes.determinant() < 0 ? -1.0 : 1.0;
  std::vector<Eigen::Vector3d> p(m.vertices.size());
  for (std::size_t i = 0; i < p.size(); ++i) p[i] = grid.to_lps(m.vertices[i]);
  const SurfaceStats st = surface_stats(
      p, m.triangles, [&](const Eigen::Vector3d& x) { return shape.signed_distance_mm(x); },
      [&](const Eigen::Vector3d& x) { return shape.normal(shape.closest_point(x)); }, sgn);
  q.dist_mean = st.dist_mean;
  q.dist_rms = st.dist_rms;
  q.dist_max = st.dist_max;
  q.normal_rms_deg = st.normal_rms_deg;
  q.normal_rms_area_deg = st.normal_rms_area_deg;
  q.volume_err = ref_volume_mm3 > 0 ? st.volume / ref_volume_mm3 - 1 : std::nan("");
  q.area_err = ref_area_mm2 > 0 ? st.area / ref_area_mm2 - 1 : std::nan("");
  q.rr_mean = st.rr_mean;
  q.rr_min = st.rr_min;
  q.rr_above_08 = st.rr_above_08;
  return q;
}

}  // namespace ctmesh::surface::test
