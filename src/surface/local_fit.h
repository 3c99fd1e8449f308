#pragma once
/// \file local_fit.h
/// INTERNAL to src/surface: weighted quadratic height fits (MLS) and the
/// per-centre sphere solver shared by the cover, the repair loop and the
/// optimisation. Not part of the public API.

#include "core/point_cloud.h"
#include "surface/point_index.h"
#include "surface/spherical_cover.h"

#include <Eigen/Core>

#include <array>
#include <limits>
#include <utility>
#include <vector>

namespace ctmesh::surface::detail {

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
  /// Largest absolute principal curvature at the origin (1/mm).
  double max_abs_curvature() const;
};

/// Builds a frame with normal n (unit).
void make_frame(const Eigen::Vector3d& n, Eigen::Vector3d& t1, Eigen::Vector3d& t2);

/// Weighted least-squares quadratic height fit of points `idx` with weights `w`
/// in the frame with normal `n` at `origin`; `scale` ~ support radius.
/// Returns valid = false when fewer than 6 points or the system is ill-conditioned.
LocalFit fit_height(const PointCloud& cloud, const std::vector<std::size_t>& idx, const std::vector<double>& w,
                    const Eigen::Vector3d& origin, const Eigen::Vector3d& n, double scale);

/// Per-centre solver of ALGORITHMS.md §8.2–8.7; thread-safe const methods.
class CoverSolver {
 public:
  CoverSolver(const PointCloud& cloud, const CoverParams& params);

  const PointCloud& cloud() const { return cloud_; }
  const PointIndex& index() const { return index_; }
  const CoverParams& params() const { return params_; }
  double diagonal_mm() const { return diag_; }
  double r_min_mm() const { return r_min_; }
  double r_max_mm() const { return r_max_; }
  double mean_spacing_mm() const { return spacing_; }

  /// Solves the sphere centred at cloud point `centre_index`, radius at most `r_cap_mm`.
  Sphere solve(std::size_t centre_index, double r_cap_mm = std::numeric_limits<double>::infinity(),
               bool* mls_failed = nullptr) const;

  /// MLS fit of the `k` nearest cloud points to x whose normals agree with `normal_hint`
  /// (dot > gate); frame normal = weighted mean normal. Used for re-projection.
  LocalFit fit_near(const Eigen::Vector3d& x, const Eigen::Vector3d& normal_hint, int k) const;

 private:
  double error_of(double q_min, double sum_w) const;

  const PointCloud& cloud_;
  CoverParams params_;
  PointIndex index_;
  std::vector<double> weight_;  ///< w_i, mm²
  std::vector<double> thickness_;  ///< local thickness per point (inf when none found), mm
  double diag_ = 1.0, r_min_ = 0.3, r_max_ = 1.0, spacing_ = 0.1;
};

}  // namespace ctmesh::surface::detail
