#pragma once
/// \file height_fit.h
/// Weighted quadratic height fits (moving least squares) and algebraic spheres of oriented point
/// sets: the local surface models shared by the blur compensation (stage F2, mean curvature) and the spherical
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

/// Algebraic sphere s(y) = u0 + u·y + u4·|y|², y = x − origin (mm), fitted to oriented points
/// with their normals as constraints (Guennebaud & Gross 2007, "Algebraic point set surfaces",
/// closed form). Unlike a height field it stays a good model where the support wraps around a
/// thin part (radius near the support's size) and reproduces spheres and planes exactly.
/// s is scaled so that |∇s| ≈ 1 on the surface; ∇s points outward (like the normals).
struct AlgebraicSphere {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d u = Eigen::Vector3d::Zero();  ///< 1
  double u0 = 0;  ///< mm
  double u4 = 0;  ///< 1/mm; > 0 where convex seen from outside (curvature 1/radius = 2·u4 on a sphere)
  bool valid = false;

  /// Nearest point of the fitted sphere (or plane) to x.
  Eigen::Vector3d project(const Eigen::Vector3d& x) const;
  /// Unit normal ∇s/|∇s| at x (outward).
  Eigen::Vector3d normal_at(const Eigen::Vector3d& x) const;
};

/// Fits the algebraic sphere to points `idx` (their normals) with weights `w` about `origin`;
/// `scale` ~ support radius (conditioning only). valid = false with fewer than 4 points, a
/// degenerate support or an imaginary sphere.
AlgebraicSphere fit_algebraic_sphere(const PointCloud& cloud, const std::vector<std::size_t>& idx,
                                     const std::vector<double>& w, const Eigen::Vector3d& origin, double scale);

/// Builds a frame with normal n (unit).
void make_frame(const Eigen::Vector3d& n, Eigen::Vector3d& t1, Eigen::Vector3d& t2);

/// Weighted least-squares quadratic height fit of points `idx` with weights `w`
/// in the frame with normal `n` at `origin`; `scale` ~ support radius.
/// Returns valid = false when fewer than 3 points or the system is ill-conditioned.
LocalFit fit_height(const PointCloud& cloud, const std::vector<std::size_t>& idx, const std::vector<double>& w,
                    const Eigen::Vector3d& origin, const Eigen::Vector3d& n, double scale);

}  // namespace ctmesh::pointcloud
