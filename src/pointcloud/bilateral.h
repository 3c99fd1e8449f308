#pragma once
/// \file bilateral.h
/// Stage F of ALGORITHMS.md (§7): bilateral filtering of an oriented point cloud along
/// its normals, with the paper's literal offset or a curvature-compensated one (default).

#include "core/point_cloud.h"
#include "pointcloud/knn.h"
#include "pointcloud/normals.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <vector>

namespace ctmesh::pointcloud {

/// Parameters of bilateral_filter().
struct BilateralParams {
  /// How a neighbour's offset h_j is measured.
  enum class Mode {
    /// h_j = ½ (n_i + n_j) · (p_j − p_i): the offset against the chord's mid-normal. Its
    /// second-order (curvature) term cancels, so a sphere with exact normals gives h_j = 0
    /// and the filter does not shrink curved surfaces (ALGORITHMS.md §7.4); noise still averages.
    compensated,
    /// h_j = n_i · (p_j − p_i), the paper's Eq. (4)–(5) with the sign of §7.2. Shrinks curved
    /// surfaces by about H·⟨t²⟩ per pass (−3.2 % volume on the vertebra phantom, §7.4).
    literal,
  };
  Mode mode = Mode::compensated;
  /// Spatial Gaussian width (mm), > 0. Default 1.056 = 3 pixels of 0.352 mm (§7.3: the paper's
  /// σ_c = 3 read as pixels); the pipeline sets 3 h from the volume.
  double sigma_c_mm = 1.056;
  /// Range (offset) Gaussian width (mm), > 0. Default 0.704 = 2 pixels of 0.352 mm.
  double sigma_s_mm = 0.704;
  NeighbourhoodParams neighbourhood;  ///< k = 10, slice-balanced 4 + 6 (§5, §7.3)
  /// Use Fleishman's ball ‖p_j − p_i‖ < 2 σ_c instead of the kNN neighbourhood (stronger).
  bool use_ball = false;
  /// Passes, >= 0; 0 returns the input unchanged. Default 1, not the paper's 3: *measured* on
  /// the vertebra phantom (1.0 mm slices, 20 HU, full pipeline), the compensated filter moves the
  /// volume by +0.004 % with 1 pass, +0.14 % with 2 and +0.28 % with 3 (`ctmesh reconstruct
  /// --passes 3` reproduces the paper).
  int passes = 1;
  /// Neighbours with n_i · n_j <= this are ignored (§5 gate against thin-plate mixing). [-1, 1].
  double compatibility_gate_cos = 0.5;
  /// Bound of one pass's displacement (mm), > 0: |d_i| is clamped to it. Default 0.25 mm
  /// (well above the sub-pixel noise of grey contours, below a pixel).
  double max_step_mm = 0.25;
  /// Strength from the noise the pass finds (default true). Each point's step is multiplied by
  /// λ = σ̂² / (σ̂² + noise_reference_mm²), σ̂ the median over the contour points (all points
  /// when there are none) of the weighted spread of their neighbours' offsets h_j about the
  /// step: about the positional noise, since the compensated offsets of a smooth surface vanish
  /// to second order. A step removes noise but moves points on features smaller than the
  /// neighbourhood (tips, ridges, fillets), and the surface stage's 40-point fits average noise
  /// again: where the noise is low the filter costs more than it gains. *Measured* (issue #3):
  /// σ̂ 0.012–0.021 mm on the 20 HU phantoms at 1 mm slices (λ 0.19–0.41), 0.049–0.054 mm on
  /// the realistic ones (60 HU, PSF 0.5 mm; λ 0.79–0.82), 0.34 mm on headsq (λ ≈ 1). Against
  /// this, the full step cost the vertebra at 20 HU 0.18–0.23° of normal error and +0.08 % of
  /// volume; no filter cost the realistic sphere 0.5° and doubled its largest distance.
  /// false, or Mode::literal (the paper's filter): the full step.
  bool adaptive_strength = true;
  /// σ_ref of the strength λ (mm), > 0: the positional noise at which a pass takes half its
  /// step. Default 0.025 mm.
  double noise_reference_mm = 0.025;
  /// Normal re-estimation between passes (§7.2); its gate and outlier removal are set by the filter.
  NormalParams normals;

  /// Throws InvalidParameter naming the bad field.
  void validate() const;
};

/// What bilateral_filter() changed.
struct BilateralReport {
  int passes = 0;
  std::size_t points = 0;
  std::size_t points_moved = 0;      ///< points with a non-zero total displacement
  std::size_t steps_clamped = 0;     ///< per-pass displacements clamped to max_step_mm (all passes)
  double mean_displacement_mm = 0;   ///< mean |p' − p| over all points (input to output)
  double max_displacement_mm = 0;
  double mean_signed_displacement_mm = 0;  ///< mean (p' − p) · n (negative = inward)
  /// Per pass: the noise estimate σ̂ (mm) and the strength λ applied (1 without adaptive_strength).
  std::vector<double> noise_mm, strength;
  double seconds = 0;
};
nlohmann::json to_json(const BilateralReport& report);

struct BilateralResult {
  PointCloud cloud;  ///< same points in the same order, moved; normals re-estimated after each pass
  BilateralReport report;
};

/// Moves every point along its normal by the bilateral average of its neighbours' offsets,
/// d_i = Σ W_c W_s h_j / Σ W_c W_s with W_c = exp(−t²/2σ_c²), W_s = exp(−h²/2σ_s²),
/// p'_i = p_i + d_i n_i, all points from the previous positions (Fleishman et al. 2003; seed
/// paper Eq. 4–5 with the sign of §7.2). After each pass the tree is rebuilt and the normals
/// re-estimated (weighted covariance, gated) and oriented to agree with the previous ones.
/// \pre input.has_normals(), unit outward normals (estimate_normals()).
/// \param field optional orientation aid passed to the normal re-estimation.
/// \throws InvalidParameter for bad params; InvalidInput when the input has no normals.
BilateralResult bilateral_filter(const PointCloud& input, const OrientationField* field,
                                 const BilateralParams& params = {});

}  // namespace ctmesh::pointcloud
