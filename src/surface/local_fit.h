#pragma once
/// \file local_fit.h
/// INTERNAL to src/surface: the per-centre sphere solver shared by the cover, the repair loop
/// and the optimisation, on the height fits of pointcloud/height_fit.h. Not part of the public API.

#include "core/point_cloud.h"
#include "pointcloud/height_fit.h"
#include "surface/point_index.h"
#include "surface/spherical_cover.h"

#include <Eigen/Core>

#include <array>
#include <limits>
#include <utility>
#include <vector>

namespace ctmesh::surface::detail {

// The height fit itself is pointcloud's (pointcloud/height_fit.h), shared with stage F2.
using pointcloud::AlgebraicSphere;
using pointcloud::fit_height;
using pointcloud::LocalFit;
using pointcloud::make_frame;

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

  /// A query point's nearest cloud point.
  struct Nearest {
    double distance_mm = std::numeric_limits<double>::infinity();
    std::size_t index = 0;
  };

  /// MLS fit of the `k` nearest cloud points to x whose normals agree with `normal_hint`
  /// (dot > CoverParams::projection_gate_cos); frame normal = weighted mean normal. Used for re-projection.
  /// With `sphere`, also the algebraic sphere on the same points and weights (left invalid when
  /// the height fit is). With `nearest`, x's nearest cloud point.
  LocalFit fit_near(const Eigen::Vector3d& x, const Eigen::Vector3d& normal_hint, int k,
                    AlgebraicSphere* sphere = nullptr, Nearest* nearest = nullptr) const;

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
