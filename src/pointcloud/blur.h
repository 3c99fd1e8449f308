#pragma once
/// \file blur.h
/// Stage F2: compensation of the scanner's blur. A CT scanner images bone through its point
/// spread function, about a Gaussian of standard deviation σ (0.3–0.7 mm). A threshold at the
/// mid-value between bone and tissue then finds the blurred edge, and on a curved surface that
/// edge lies inside the true one: blurring with a Gaussian of variance σ² is the heat flow for
/// time σ²/2, under which the mid-value level set moves by mean-curvature flow to first order,
/// so the edge found is displaced inward by δ = σ² H (H the mean curvature, positive where
/// convex; a sphere of radius R comes out σ²/R too small, a cylinder σ²/2R). This stage moves
/// each point outward by that δ, with H from a weighted quadratic height fit of its neighbours.
/// *Measured* on the realistic-imaging phantoms (σ 0.5 mm, 60 HU, 1 mm slices), see issue #3.
/// Off by default (σ = 0): the scanner's σ is a property of the data, not of the method.

#include "core/point_cloud.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>

namespace ctmesh::pointcloud {

/// Parameters of compensate_blur().
struct BlurParams {
  /// Standard deviation of the scanner's Gaussian point spread function (mm), >= 0; 0 (default)
  /// switches the stage off.
  double psf_sigma_mm = 0.0;
  /// Radius of the neighbourhood of the curvature fit (mm), > 0. Default 3.0: the fit needs
  /// neighbours on 5–7 slices of 1 mm; *measured* on the realistic torus, 2.0 left enough noise
  /// in H to raise the normal error from 4.49° to 4.57°.
  double fit_radius_mm = 3.0;
  /// Neighbours whose normal makes more than acos(this) with the point's are left out of the
  /// fit (the other side of a thin plate), in [-1, 1). Default 0.5 (60°).
  double compatibility_cos = 0.5;
  /// Bound of the displacement (mm), > 0: |δ| is clamped to it. Default 0.25 mm (σ²H for a
  /// radius of 1 mm at σ 0.5 mm; thinner structures are not resolved by the scanner anyway).
  double max_shift_mm = 0.25;
  /// \throws InvalidParameter naming the bad field.
  void validate() const;
};

/// What compensate_blur() did.
struct BlurReport {
  bool run = false;                    ///< psf_sigma_mm > 0
  double psf_sigma_mm = 0;
  std::size_t points = 0;
  std::size_t fits_failed = 0;         ///< too few compatible neighbours or ill-conditioned: not moved
  std::size_t shifts_clamped = 0;      ///< |σ² H| above max_shift_mm
  double mean_curvature_mean_per_mm = 0;  ///< mean H over the fitted points
  double mean_shift_mm = 0;            ///< mean signed shift along the normal (positive = outward)
  double max_abs_shift_mm = 0;
  double seconds = 0;
};
nlohmann::json to_json(const BlurReport& report);

struct BlurResult {
  PointCloud cloud;  ///< same points, order and normals; positions moved along the normals
  BlurReport report;
};

/// Moves every point p_i along its unit outward normal n_i by σ² H_i. H_i is the mean curvature
/// at p_i of the height fit (pointcloud/height_fit.h) in the frame of n_i to the neighbours
/// within fit_radius_mm whose normals are compatible (Gaussian weights of width
/// fit_radius_mm / 2), averaged with the same weights over that neighbourhood. Every point uses
/// the input positions (the result does not depend on the order); points in parallel. σ = 0
/// returns the input.
/// \pre input.has_normals() (estimate_normals()).
/// \throws InvalidParameter for bad params; InvalidInput when the input has no normals.
BlurResult compensate_blur(const PointCloud& input, const BlurParams& params = {});

}  // namespace ctmesh::pointcloud
