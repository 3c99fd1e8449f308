#pragma once
/// \file height_fit.h
/// Weighted quadratic height fits (moving least squares) of oriented point sets: the local
/// surface model shared by the blur compensation (stage F2, mean curvature) and the spherical
/// cover, its connectivity repair and the optimisation (src/surface: projection, normals).

#include "core/point_cloud.h"

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <vector>

namespace ctmesh::pointcloud {

/// h(u, v) = Σ a_k φ_k(u/s, v/s) over {1, u, v, u², uv, v²} in the frame (t1, t2, n) at origin.
struct LocalFit {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d t1 = Eigen::Vector3d::UnitX(), t2 = Eigen::Vector3d::UnitY(), n = Eigen::Vector3d::UnitZ();
  double scale = 1.0;
  std::array<double, 6> a{};
  bool valid = false;

  /// Point of the fitted surface above/below x (projection along n).
  Eigen::Vector3d project(const Eigen::Vector3d& x) const;
  /// Unit normal of the fitted surface at the tangential position of x (oriented like n).
  Eigen::Vector3d normal_at(const Eigen::Vector3d& x) const;
  /// Mean curvature of the fitted surface at the origin, positive where convex seen from outside (1/mm).
  double mean_curvature() const;
  /// Second fundamental form at the origin in the (t1, t2) basis (1/mm), positive where convex
  /// seen from outside: its half trace is mean_curvature().
  Eigen::Matrix2d second_fundamental_form() const;
  /// Largest absolute principal curvature at the origin (1/mm).
  double max_abs_curvature() const;
};

/// Builds a frame with normal n (unit).
void make_frame(const Eigen::Vector3d& n, Eigen::Vector3d& t1, Eigen::Vector3d& t2);

/// Weighted least-squares quadratic height fit of points `idx` with weights `w`
/// in the frame with normal `n` at `origin`; `scale` ~ support radius.
/// Returns valid = false when fewer than 3 points or the system is ill-conditioned.
LocalFit fit_height(const PointCloud& cloud, const std::vector<std::size_t>& idx, const std::vector<double>& w,
                    const Eigen::Vector3d& origin, const Eigen::Vector3d& n, double scale);

}  // namespace ctmesh::pointcloud
