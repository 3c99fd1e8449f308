#pragma once
/// \file resample_slices.h
/// Thick slices (issue #25): a volume resampled along the slice axis by shape-based
/// interpolation (Raya & Udupa 1990; Herman, Zheng & Bucholtz 1992), so that the surface
/// between two slices comes from a field that varies smoothly across them instead of from
/// the stacked contours and a linear crossing per voxel column, which leave a kink at every
/// slice (the terraces).
///
/// Per input slice k: the in-plane signed distance D_k(x, y) (mm, negative inside) to the
/// sub-pixel iso-contour of the grey values at `threshold` — an exact 2-D Euclidean distance
/// transform (Felzenszwalb & Huttenlocher 2012) seeded at the pixels next to the contour with
/// their sub-pixel distance (T − g)/|∇g|. Along each pixel column D is interpolated by a cubic
/// Hermite spline with centred (non-uniform) derivatives, C¹ across the slices, at n_k − 1
/// new positions inside gap k (n_k = ⌈step_k / (max_step_px · pixel)⌉; uneven steps are
/// handled per gap). The output's grey values encode the interpolated distance near the
/// surface, T − c·D for |D| ≤ ramp (c the median grey gradient at the contour, HU/mm), and
/// away from it the grey values interpolated linearly between the slices (air stays air for
/// the body mask), forced to the side D says. The input slices keep D's encoding too, so the
/// iso-surface at T of the output is the shape-based surface everywhere.

#include "core/volume.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <limits>
#include <vector>

namespace ctmesh::interp {

struct ResampleParams {
  /// Level of the surface in the volume's units (HU for CT), finite. The pipeline sets the
  /// segmentation threshold.
  double threshold = 200.0;
  /// Resample only when the mean slice step exceeds this many in-plane pixels (the smaller
  /// spacing), > 1. Default 4: thick routine slices are resampled, thin-slice series (up to
  /// about three pixels per step) are left as they are (which volumes fall where:
  /// docs/thick_slices.md).
  double min_step_px = 4.0;
  /// Largest output step, in in-plane pixels, > 0. Default 2.5: near-isotropic voxels at a
  /// fraction of an isotropic grid's size.
  double max_step_px = 2.5;
  /// Half-width of the band in which the output encodes the distance, in output steps, > 0.
  /// Default 3 (the contours and gap crossings of the pipeline only look one step away).
  double ramp_steps = 3.0;
  /// true (default): where a column's grey value crosses the threshold between two slices, the
  /// column's interpolated distance is read through a monotone warp of the gap (values at the
  /// slices kept) so that its zero lies at the edge height of the slice-profile model — box slabs of the step, the bone fraction of
  /// the two slabs, levels from the slices beyond (or, where the column holds bone in one or two
  /// slices only, the volume's bone level) — as the pipeline's partial-volume gap samples do.
  /// false: shape-based interpolation alone, which flattens whatever is thinner than two slabs.
  bool partial_volume_heights = true;
  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// True when resample_slices() would resample `grid` (mean step > min_step_px pixels).
bool needs_resampling(const Grid& grid, const ResampleParams& params);

struct ResampleReport {
  bool resampled = false;
  int input_slices = 0;
  int output_slices = 0;
  double input_mean_step_mm = 0.0;
  double output_max_step_mm = 0.0;
  double contrast_hu_per_mm = 0.0;  ///< c: median |∇g| at the contour pixels
  std::size_t contour_pixels = 0;   ///< pixels next to the contour over all input slices
  double bone_level = std::numeric_limits<double>::quiet_NaN();  ///< median grey value > 2 pixels inside the contours
  std::size_t partial_volume_columns = 0;  ///< (gap, column) pairs warped to a partial-volume height
  std::size_t thin_columns = 0;            ///< of them, with the volume's bone level (bone in one or two slices)
  double seconds = 0.0;
};

struct ResampleResult {
  Volume volume;  ///< same frame (origin, axes, pixels), slice_z_mm refined
  ResampleReport report;
};

/// Resamples `volume` as described in the file comment; when needs_resampling() is false the
/// volume is returned unchanged (report.resampled = false).
/// \throws InvalidParameter if `params` is invalid; InvalidInput if the volume is invalid.
ResampleResult resample_slices(const Volume& volume, const ResampleParams& params = {});

nlohmann::json to_json(const ResampleReport& report);

}  // namespace ctmesh::interp
