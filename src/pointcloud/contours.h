#pragma once
/// \file contours.h
/// Stage C of ALGORITHMS.md (§4): closed sub-pixel contours per slice and the 3-D
/// points made from them, plus gap samples between slices and cap samples where the
/// selected bone is cut by the first or last slice. Everything in the grid frame (mm).

#include "core/point_cloud.h"
#include "core/volume.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <limits>
#include <vector>

namespace ctmesh::pointcloud {

/// Parameters of extract_points().
struct ContourParams {
  /// Which scalar field the contours are drawn on (ALGORITHMS.md §4.1, *measured*).
  enum class Source {
    grey,       ///< marching squares on the volume values at `iso_value` (threshold segmentation)
    level_set,  ///< marching squares on the Chan–Vese level set at level 0
    mask,       ///< marching squares on the binary mask at level 0.5 (label-map input only)
  };
  Source source = Source::grey;  ///< default grey: 8° / 0.036 mm vs 29° / 0.13 mm for the mask (§4.1)
  /// Grey source: level (volume units, HU for CT) of the contours; use the segmentation
  /// threshold. Finite. Default 300 HU.
  double iso_value = 300.0;
  /// Add between-slice samples where the selected region changes between two slices and
  /// the column is farther than one pixel from both slice contours (§4.3, essential).
  bool gap_samples = true;
  /// Add samples half a slice beyond the first / last slice over the bone interior (§4.3).
  bool cap_samples = true;
  /// With cap_samples: also continue the first / last slice's contours as a vertical wall up to
  /// the cap plane (rows at most one pixel apart, the last one on the plane), so that a bone cut
  /// by the scan's range ends in a sharp rim, as marching cubes closes it, instead of a corner
  /// rounded by the local fits over the unsampled half slice. Default true. *Measured* (volume
  /// vs grey MC, `ctmesh run`): TotalSegmentator (a 40 mm slab, 2 mm slices) −2.48 % → −0.77 %,
  /// LIDC2 −0.81 % → −0.50 %, headsq −1.08 % → −0.58 %.
  bool cap_rim_samples = true;
  /// How the height of a gap sample between two slices is found (§4.3).
  enum class GapHeight {
    /// Shape-based interpolation of the in-plane signed distances to the two slices'
    /// sub-pixel contours (exact for a plane); the linear field crossing where one of
    /// the two slices has no contour. For the mask source: distances to the binary 0.5 level.
    shape_based,
    /// Linear crossing of the field (grey values or level set) along the pixel column.
    field_linear,
    /// Grey source: the bone fraction of the column's two voxels (levels from the samples one
    /// slice beyond), i.e. the partial-volume height; exact for planes under box slice profiles.
    /// Moved to the threshold's level, (½ − τ)·Δz out with τ the threshold's place between the
    /// two levels, so that it matches the in-plane contours (on the phantoms the threshold is
    /// the midpoint, τ = ½). Only where the column runs monotonically over the four slices (one
    /// edge); elsewhere (thin plates, window outside the grid) the linear crossing of the grey
    /// values. Normals as shape_based. *Measured*: without the two rules (threshold level,
    /// one edge) the gap samples lay 0.56 mm inside MC on headsq (−1.21 % of volume) and the
    /// vertebra phantom at 1 mm slices had RMS 0.062 mm, max 0.87 mm, normals 8.7°; with them
    /// −0.46 %, and 0.036 mm, 0.27 mm, 5.3°.
    partial_volume,
  };
  /// Default partial_volume. *Measured* (ctmesh_pointcloud_bench, 1.0 mm slices, 20 HU): gap
  /// samples' mean |d| to the truth 0.019 mm on the torus, 0.028 mm on the vertebra, against
  /// 0.047 / 0.052 (field_linear) and 0.10 / 0.13 (shape_based).
  GapHeight gap_height = GapHeight::partial_volume;
  /// Gap and cap samples farther than 2 * stride pixels from the slice contours are kept
  /// only on every `sample_stride_px`-th column and row, >= 1 (1 keeps all). Default 2.
  int sample_stride_px = 2;
  /// Dense gap samples when the grey values' relative noise (ContourReport::relative_noise) is
  /// at most this: every column whose sign changes between two slices gets one, including the
  /// walls (both contours within a pixel, whose bulge between the slices the contours miss: a
  /// process's rounded end) and the rims (one contour near, the other far: the end of a process,
  /// a small bump), which otherwise are left out and thinned like the columns far from both
  /// contours. A gap sample's height comes from two voxel values, so it carries about relative
  /// noise × slice step of error, far more than an in-plane contour point. >= 0 (0: never
  /// dense). Default 0.03. *Measured* (issue #3, 1 mm slices, vertebra phantom at 20 HU,
  /// relative noise 0.017, six seeds): dense rims took normals 2.85–3.07° → 2.75–2.96° and max
  /// distance 0.20–0.37 → 0.14–0.36 mm; dense walls then max 0.102–0.148 → 0.100–0.104 mm and
  /// normals 2.77–2.91° → 2.65–2.83°. The realistic phantoms at 60 HU (0.05) stay sparse: dense
  /// rims cost the sphere 0.4° and the torus 0.6°, dense walls the sphere 0.26°.
  double dense_gap_max_relative_noise = 0.03;
  /// Columns with bone in one slice only (tissue in the slices on both sides: a plate or a
  /// process's end thinner than about two slice steps) keep every gap sample, walls and rims
  /// included, whatever the noise: the structure is smaller than the neighbourhoods of the
  /// fits and each of its few samples counts. Default true. *Measured* (issue #3, realistic
  /// vertebra, σ 0.5 mm, 60 HU, `--psf-sigma-mm auto`): max distance 0.83 → 0.35 mm (a
  /// transverse process's end, where 5 of 40 neighbours had been left to the fit), normals
  /// 5.19 → 4.87°, RMS 0.049 → 0.046 mm; sphere 3.12 → 3.18°, torus 3.64 → 3.67°.
  bool dense_thin_columns = true;

  /// Throws InvalidParameter naming the bad field.
  void validate() const;
};

/// One closed polyline of one slice; its vertices are cloud points [first, first + count).
struct Contour {
  int slice = 0;               ///< slice index k
  std::size_t first = 0;       ///< index of its first point in ContourResult::cloud
  std::size_t count = 0;       ///< number of vertices (>= 3)
  double signed_area_mm2 = 0;  ///< > 0 for outer loops (bone on the left, counter-clockwise), < 0 for holes
};

/// What extract_points() did.
struct ContourReport {
  std::size_t slices_with_contours = 0;
  std::size_t contours = 0;        ///< closed loops
  std::size_t holes = 0;           ///< loops with negative signed area
  std::size_t open_chains = 0;     ///< unclosed chains dropped (0 unless the field is degenerate)
  std::size_t contour_points = 0;
  std::size_t gap_points = 0;
  /// Gap samples placed by the partial-volume height (GapHeight::partial_volume); the others
  /// take the linear crossing of the column (a thin bone in one or two slices, a window cut
  /// by the first or last slice).
  std::size_t gap_points_partial_volume = 0;
  /// Gap samples of columns with bone in one slice only (a plate or a process's end thinner
  /// than about two slice steps), all kept whatever the noise (ContourParams::dense_thin_columns).
  std::size_t gap_points_thin = 0;
  std::size_t cap_points = 0;
  std::size_t rim_points = 0;      ///< wall samples between the first / last slice and its cap
  std::size_t sign_disagreements = 0;  ///< voxels whose field sign was forced to agree with the mask
  /// Grey values' noise over their contrast: 1.4826 MAD of neighbouring differences / √2 deep
  /// inside the selection, over the median there minus the median of a shell 2–4 pixels
  /// outside. NaN when not estimated (no gap samples, mask source, too few voxels).
  double relative_noise = std::numeric_limits<double>::quiet_NaN();
  bool dense_gap_samples = false;  ///< every sign-changing column sampled (see dense_gap_max_relative_noise)
  bool level_set_negated = false;      ///< level_set source: the level set was negative inside
  double seconds = 0.0;
};
nlohmann::json to_json(const ContourReport& report);

/// Result of extract_points().
struct ContourResult {
  /// Points (grid frame, mm) with initial outward normals: in-plane polyline normals for
  /// contour points, the normalised field gradient for gap samples, ±e_z for caps.
  PointCloud cloud;
  std::vector<Contour> contours;  ///< closed loops in slice order
  std::vector<int> contour_id;    ///< per point: index into `contours`, -1 for gap / cap samples
  ContourReport report;
};

/// Extracts the sub-pixel contours of the region `selected` and turns them into points.
///
/// The field (grey values minus `iso_value`, or the level set) is used only where its sign
/// agrees with the mask: voxels where it disagrees are clamped to a tiny value of the mask's
/// sign. So the contours have exactly the topology of the selected mask (other components at
/// the same threshold, filled holes are ignored) and the sub-pixel position of the grey
/// iso-line wherever the mask came from the same threshold. Outside the grid counts as
/// background. Loops keep the bone on their left (outer loops counter-clockwise in x–y).
/// Saddle cells are resolved by the cell-centre mean.
/// \param level_set per-voxel Chan–Vese level set on volume.grid (either sign convention;
///        detected from the mask); required for Source::level_set, ignored otherwise.
/// \throws InvalidParameter for bad params; InvalidInput when the mask grid or the level-set
///         size does not match the volume, or the level set is missing for Source::level_set.
ContourResult extract_points(const Volume& volume, const Mask& selected, const std::vector<float>* level_set,
                             const ContourParams& params = {});

}  // namespace ctmesh::pointcloud
