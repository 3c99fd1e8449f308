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
/// An anisotropic blur of covariance Σ (in-plane σ, a wider one along the slice axis from the
/// slice thickness) moves it by δ = ½ tr(Σ_t II), Σ_t the tangential part of Σ and II the
/// second fundamental form; σ²H is the isotropic case. estimate_psf() measures σ from the grey
/// values by fitting a blurred step to the profiles along the normals.
/// *Measured* on the realistic-imaging phantoms (σ 0.5 mm, 60 HU, 1 mm slices), see issue #3.
/// Off by default (σ = 0): the scanner's σ is a property of the data, not of the method.

#include "core/point_cloud.h"
#include "core/volume.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>

namespace ctmesh::pointcloud {

/// Parameters of compensate_blur().
struct BlurParams {
  /// Standard deviation of the scanner's Gaussian point spread function (mm), >= 0; 0 (default)
  /// switches the stage off.
  double psf_sigma_mm = 0.0;
  /// Standard deviation along the slice axis (grid k, mm): < 0 (default) means the same as
  /// psf_sigma_mm; else >= 0. CT slices are boxes of the slice thickness w, which adds w²/12.
  double psf_sigma_axial_mm = -1.0;
  /// Thickness of the slice profile (mm), >= 0: each slice averages the bone over a box of this
  /// width along the slice axis, which blurs the edge like a Gaussian of variance w²/12 there (to
  /// first order) on top of the PSF. 0 (default here) = none; pipeline::reconstruct() sets the
  /// volume's mean slice step (ReconstructParams::slice_profile). The stage runs when either
  /// variance is above 0.
  double slice_thickness_mm = 0.0;
  /// Radius of the neighbourhood of the curvature fit (mm), > 0. Default 2.0: the fit needs
  /// neighbours on 3–5 slices of 1 mm, and a wider one averages the curvature of thin parts
  /// with their surroundings. *Measured* on the realistic phantoms (σ 0.5 mm, 60 HU, 1 mm
  /// slices, `--psf-sigma-mm auto`), 3.0 → 2.0: vertebra RMS distance 0.052 → 0.049 mm, normals
  /// 5.34 → 5.19°, area −0.50 → −0.01 %; sphere 3.04 → 3.12°, torus 3.55 → 3.64° (noisier H);
  /// 1.5 gave the vertebra 0.048 mm but the torus 3.84°. pipeline::reconstruct() widens it to at
  /// least 3 in-plane pixels and 1.5 slice steps: with 3 mm, 99 % of the fits failed on headsq's
  /// 3.2 mm pixels and a third on LIDC2's 1.4 × 1.4 × 2.5 mm voxels (so on the real volumes of
  /// ../shared/data, all at slices of 1.5 mm or more, the default does not matter).
  double fit_radius_mm = 2.0;
  /// Neighbours whose normal makes more than acos(this) with the point's are left out of the
  /// fit (the other side of a thin plate), in [-1, 1). Default 0.5 (60°).
  double compatibility_cos = 0.5;
  /// Bound of the displacement (mm), > 0: |δ| is clamped to it. Default 0.25 mm (σ²H for a
  /// radius of 1 mm at σ 0.5 mm; thinner structures are not resolved by the scanner anyway).
  double max_shift_mm = 0.25;
  /// \throws InvalidParameter naming the bad field.
  void validate() const;
};

/// `params` with its grid-dependent parts filled in for a volume on `grid`: fit_radius_mm at
/// least 3 in-plane pixels and 1.5 mean slice steps (the curvature fit needs neighbours on a few
/// pixels and slices), and, when `slice_profile` is true and no thickness is given
/// (slice_thickness_mm == 0), the mean slice step as the slice thickness; `slice_profile` false
/// sets it to 0. What pipeline::reconstruct() runs.
BlurParams blur_params_for_grid(BlurParams params, const Grid& grid, bool slice_profile);

/// What compensate_blur() did.
struct BlurReport {
  bool run = false;                    ///< psf_sigma_mm > 0 or slice_thickness_mm > 0
  double psf_sigma_mm = 0;
  double psf_sigma_axial_mm = 0;       ///< the PSF's axial σ used
  double slice_thickness_mm = 0;       ///< the slice profile's box width used
  double sigma_axial_total_mm = 0;     ///< sqrt(σ_axial² + w²/12): the axial blur compensated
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

/// Moves every point p_i along its unit outward normal n_i by δ_i = ½ tr(Σ_t II_i) (σ² H_i when
/// isotropic), Σ = diag(σ², σ², σ_axial² + w²/12) in the grid frame of the cloud. II_i is the second
/// fundamental form at p_i of the height fit (pointcloud/height_fit.h) in the frame of n_i to
/// the neighbours within fit_radius_mm whose normals are compatible (Gaussian weights of width
/// fit_radius_mm / 2); δ is averaged with the same weights over that neighbourhood. Every point uses
/// the input positions (the result does not depend on the order); points in parallel. σ = 0 and
/// w = 0 return the input.
/// \pre input.has_normals() (estimate_normals()).
/// \throws InvalidParameter for bad params; InvalidInput when the input has no normals.
BlurResult compensate_blur(const PointCloud& input, const BlurParams& params = {});

/// Parameters of estimate_psf().
struct PsfEstimateParams {
  /// Profiles run from -L (inside) to +L along the normal, L = max(half_length_mm, 4 pixels),
  /// > 0. Default 1.5 mm: 3σ of a 0.5 mm PSF, short enough to stay clear of the far side of
  /// most cortical plates.
  double half_length_mm = 1.5;
  std::size_t max_profiles = 3000;  ///< points used, evenly strided over the cloud, >= 1
  /// A fitted step must rise by at least this (volume units, HU) from outside to inside, >= 0.
  double min_contrast = 100.0;
  /// Only contour points whose normal has |n_k| <= this are profiled, in (0, 1]. Default 0.3
  /// (17° from the slice plane): their in-plane profile is the edge's, little foreshortened.
  double in_plane_max_nz = 0.3;
  /// \throws InvalidParameter naming the bad field.
  void validate() const;
};

/// Fitted profiles estimate_psf() needs for a σ.
inline constexpr std::size_t kMinPsfProfiles = 20;

/// What estimate_psf() measured.
struct PsfEstimate {
  bool ok = false;               ///< >= kMinPsfProfiles profiles fitted and resolved
  bool resolved = false;         ///< σ >= 0.4 pixel: sharper edges come out as the pixel's box
  double sigma_mm = 0;           ///< in-plane σ: median over the fitted profiles (0: fewer than kMinPsfProfiles)
  double sigma_mad_mm = 0;       ///< median absolute deviation of those σ
  /// Along the slice axis: sqrt(σ² + max(0, w² - p²)/12) for slice step w and mean pixel size
  /// p (the slice box replaces the pixel's). Profiles along the slice axis are not fitted: sampled
  /// every w and interpolated linearly, they would measure the interpolation too.
  double sigma_axial_mm = 0;
  std::size_t profiles = 0;      ///< points chosen (every k-th); only in-plane contour points are profiled
  std::size_t fitted = 0;        ///< of them, fitted with the contrast and σ, t0 in range
  double seconds = 0;
};
nlohmann::json to_json(const PsfEstimate& estimate);

/// Measures the scanner's blur from the grey values around the points: for up to max_profiles
/// contour points (evenly strided; grid frame, outward normals near the slice plane) it takes
/// the voxels of the point's slice within one pixel of the normal's line, at distance t along
/// it, and fits a blurred step lo + (hi - lo) Φ(-(t - t0)/σ) by Levenberg–Marquardt; σ is the
/// median. Slice thickness is taken equal to the slice step.
/// \pre cloud in the grid frame of `volume`. A cloud without normals or slice indices gives
/// ok = false.
/// \throws InvalidParameter for bad params.
PsfEstimate estimate_psf(const Volume& volume, const PointCloud& cloud, const PsfEstimateParams& params = {});

}  // namespace ctmesh::pointcloud
