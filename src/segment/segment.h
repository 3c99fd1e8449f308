#pragma once
/// \file segment.h
/// Stage B: CT volume -> binary bone mask (ALGORITHMS.md §3).
///
/// Steps of segment():
/// 1. Initial mask `value > threshold` (units of the volume: HU, or raw scanner / display units).
/// 2. Method::chan_vese only: per slice (in parallel with TBB), the Chan–Vese flow of
///    chan_vese.h on the bone window of the slice, restricted to a narrow band (pixels within
///    roi_margin_mm of the initial mask; with Selection::body only initial pixels inside the
///    body count), initialised with the pixel signed distance of the initial mask clipped to
///    ±init_clip_px; mask = φ >= 0; 2-D components below min_slice_component_px pixels are
///    removed (§3.5).
/// 3. 3-D components (6-connectivity) and their selection (Selection). The default keeps
///    the components inside the patient's body (body_mask(): trunk plus arms): those with
///    most voxels outside it (the PET/CT couch, a table, objects beside the patient) are
///    dropped, and so are components smaller than min_component_mm3. "Keep the largest" is
///    not the default because on real data the largest component above a bone threshold can
///    be the couch. When the volume shows no body outline (BodyMaskStats::coverage below
///    min_body_coverage, e.g. display-windowed exports with fat = air = 0) the default falls
///    back to min_volume and says so in the report's warnings.
/// 4. Optional cavity filling (fill_cavities, components.h).
///
/// Measured on the real volumes of ../shared/data (tests/segment): TotalSegmentator slab at
/// 200 HU: couch removed, 99 % of the T11/T12 voxels above 200 HU kept (recall 0.55 of the
/// labels: their cancellous median is about 220 HU), humeri 0.76; Chan–Vese: vertebra recall
/// 0.93, ribs 0.95 (λ2 = 7 moves the boundary to about 70–100 HU there, so contrast vessels
/// next to bone, e.g. part of the aorta, join the mask). LIDC2 at 120: no outline (coverage
/// 0.34), spine kept in 131 of 133 slices. vtk_headsq at 1150: body threshold 562 (Otsu).

#include "core/volume.h"
#include "segment/chan_vese.h"

#include <Eigen/Dense>
#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace ctmesh::segment {

/// How the per-voxel bone decision is made.
enum class Method {
  threshold,  ///< value > threshold (default)
  chan_vese,  ///< per-slice Chan–Vese initialised from the threshold mask (§3)
};

/// Which 3-D components of the bone mask are kept.
enum class Selection {
  body,        ///< inside the body mask and >= min_component_mm3 (default)
  largest,     ///< only the largest component (no body test)
  min_volume,  ///< every component >= min_component_mm3 (no body test)
  at_point,    ///< the component containing (or nearest to) seed_point_lps_mm
};

/// Parameters of segment(). Intensity fields are in the volume's units (Volume::unit).
struct SegmentParams {
  Method method = Method::threshold;  ///< default threshold
  /// Bone threshold in the volume's units: voxels with value > threshold are bone.
  /// Default 200 (HU, cancellous bone). Raw volumes need their own value (vtk_headsq: 1150,
  /// LIDC2: 120). Finite.
  double threshold = 200.0;
  Selection selection = Selection::body;  ///< default body
  /// Components below this volume are dropped by Selection::body and Selection::min_volume.
  /// Default 100 mm³ (0.1 ml: bone fragments, calcifications, noise). >= 0.
  double min_component_mm3 = 100.0;
  /// Selection::body and Selection::min_volume also drop components below this fraction of the
  /// largest kept one. Default 2e-3: twice the print gate's tiny-shell fraction (check::CheckParams,
  /// 1e-3), because the smooth surface of a small component encloses less than its voxels; a
  /// kept component then never fails the gate as a tiny shell (headsq: 12 did). In [0, 1).
  double min_component_fraction = 2e-3;
  /// Selection::at_point: a point in the LPS patient frame (mm) inside the wanted component.
  Eigen::Vector3d seed_point_lps_mm = Eigen::Vector3d::Zero();
  /// Selection::at_point: when the seed voxel is not bone, the nearest bone voxel within this
  /// distance is used. Default 5 mm. >= 0.
  double seed_search_mm = 5.0;
  /// Fill cavities of the selected mask (background regions not connected to the volume's
  /// border, e.g. a marrow space below the threshold), so that the surface is the outer
  /// surface only. Default true (the pipeline meshes outer bone surfaces).
  bool fill_cavities = true;

  /// Body mask threshold in the volume's units (Selection::body only). NaN (default) =
  /// automatic: −300 HU for hounsfield volumes; for raw volumes the Otsu threshold of the
  /// samples below `threshold` (which separates air from soft tissue). Otherwise finite and
  /// < threshold.
  double body_threshold = std::numeric_limits<double>::quiet_NaN();
  /// Radius of the 2-D morphological opening (elliptic, in mm) of each body slice, which cuts
  /// thin bridges (couch pads, clothing, skin folds) before the largest 2-D component is kept.
  /// Default 3 mm. >= 0 (0 = no opening).
  double body_opening_mm = 3.0;
  /// Besides the largest 2-D body component of a slice, other components at least this large
  /// (mm²) that are mostly soft tissue (at least half of their pixels at or below `threshold`)
  /// also count as body: arms lying apart from the trunk. A couch or table is mostly denser
  /// material or thinner than the opening, so it is not. Default 1500 mm²; infinity keeps only
  /// the largest component. >= 0.
  double body_min_part_mm2 = 1500.0;
  /// Selection::body drops a component when more than this fraction of its voxels lies outside
  /// the body mask. Default 0.5 ("most voxels outside"). In [0, 1].
  double max_outside_body_fraction = 0.5;
  /// Selection::body: when the body mask holds less than this fraction of the voxels above the
  /// body threshold (BodyMaskStats::coverage), the body outline is judged not found (e.g. a
  /// display-windowed export where fat, muscle and air are all 0, like LIDC2: coverage 0.34,
  /// against 0.95 for the TotalSegmentator slab with its couch and 0.99 for vtk_headsq); then
  /// the selection falls back to min_volume with a warning. Default 0.8. In [0, 1].
  double min_body_coverage = 0.8;

  /// Chan–Vese flow parameters (paper defaults, 8-bit intensity scale; see chan_vese.h).
  ChanVeseParams chan_vese;
  /// Chan–Vese: intensity window mapped linearly to [0, 255] (values clamp), volume units.
  /// NaN (default) = automatic: [−500, 1500] HU for hounsfield volumes (§3.4), the sample
  /// range [min, max] for raw volumes. Otherwise finite, window_lo < window_hi.
  double window_lo = std::numeric_limits<double>::quiet_NaN();
  double window_hi = std::numeric_limits<double>::quiet_NaN();  ///< see window_lo
  /// Chan–Vese: width (mm) of the band around a slice's initial mask that is evolved and over
  /// which c1, c2 are taken (§3.4: c2 then describes the tissue next to the bone rather than
  /// air and distant organs). The contour cannot grow beyond it. Default 10 mm. >= 0.
  double roi_margin_mm = 10.0;
  /// Chan–Vese: the initial φ (pixel signed distance of the initial mask) is clipped to
  /// ±init_clip_px. Default 10 (§3.5). > 0.
  double init_clip_px = 10.0;
  /// Chan–Vese: length is measured in pixels, so the same μ regularises more in millimetres on
  /// coarser pixels. When > 0, μ is multiplied by mu_reference_pixel_mm / h (h = in-plane pixel
  /// size, geometric mean of x and y) to keep the physical regularisation of a scanner with
  /// that pixel size: 0.352 reproduces the seed paper's (ALGORITHMS.md §3.3). Default 0 = μ as
  /// given (literal paper value per pixel). >= 0.
  double mu_reference_pixel_mm = 0.0;
  /// Chan–Vese: 2-D components (4-connected) smaller than this are removed per slice.
  /// Default 5 pixels (§3.5). >= 0.
  int min_slice_component_px = 5;

  /// Throws InvalidParameter naming the field when one is out of range.
  void validate() const;
};

/// Why a 3-D component ended where it did.
enum class ComponentFate { kept, outside_body, too_small, not_selected };

/// One 3-D component of the bone mask before selection.
struct ComponentInfo {
  std::size_t voxels = 0;
  double volume_mm3 = 0;
  /// Fraction of its voxels outside the body mask; -1 when no body mask was computed.
  double outside_body_fraction = -1;
  Eigen::Vector3d centroid_lps_mm = Eigen::Vector3d::Zero();
  ComponentFate fate = ComponentFate::kept;
};

/// The body mask used by Selection::body.
struct BodyMaskStats {
  bool computed = false;
  double threshold = 0;         ///< in the volume's units
  std::string threshold_source; ///< "parameter", "default -300 HU" or "otsu below bone threshold"
  std::size_t voxels = 0;
  double volume_mm3 = 0;
  int empty_slices = 0;         ///< slices without any body pixel
  std::size_t extra_parts = 0;  ///< 2-D components kept besides the largest one (summed over slices)
  double bone_inside_fraction = 0;  ///< fraction of the voxels above the bone threshold inside the body mask
  /// Fraction of the voxels above the body threshold that the body mask holds. A real body
  /// outline holds nearly all of them (only a couch, clothing and noise lie outside); when the
  /// body threshold only picks up fragments (no visible outline) it is small.
  double coverage = 0;
  bool used = false;            ///< false when the body outline was judged not found (fallback)
};

/// Summary of the per-slice Chan–Vese runs.
struct ChanVeseSummary {
  bool run = false;
  double window_lo = 0, window_hi = 0;  ///< window used, volume units
  double mu = 0;            ///< length weight used (after mu_reference_pixel_mm scaling)
  int slices_run = 0;       ///< slices with an initial mask (others stay empty)
  int iterations_min = 0, iterations_max = 0;
  double iterations_mean = 0;
  int last_flip_sweep_max = 0;    ///< latest sweep in which a pixel changed side, over the slices
  double last_flip_sweep_mean = 0;
  double rms_change_px_max = 0;   ///< largest last-sweep RMS change over the slices
  std::size_t sign_changes = 0;   ///< pixels whose side changed against the initial mask
  std::size_t small_components_removed_px = 0;
  int slices_negated = 0;
  double c1_mean = 0, c2_mean = 0;  ///< mean over slices, 8-bit window scale
  double seconds_per_slice_mean = 0, seconds_per_slice_max = 0;
  double roi_fraction = 0;        ///< evolved band pixels / all pixels of the run slices
  std::vector<int> slice_index;   ///< per run slice: k
  std::vector<ChanVeseSliceStats> slices;  ///< per run slice, same order
};

/// What segment() did; printed by the CLI and saved in --report.
struct SegmentReport {
  Method method = Method::threshold;
  Selection selection = Selection::body;
  double threshold = 0;
  std::size_t voxels_above_threshold = 0;  ///< initial mask
  std::size_t voxels_before_selection = 0; ///< after Chan–Vese (= initial for threshold)
  std::size_t voxels = 0;                  ///< final mask
  double volume_mm3 = 0;                   ///< final mask
  std::size_t components_found = 0;
  std::size_t components_kept = 0;
  std::size_t dropped_outside_body = 0;
  std::size_t dropped_too_small = 0;
  std::size_t dropped_not_selected = 0;
  double dropped_outside_body_mm3 = 0;
  double dropped_too_small_mm3 = 0;
  double dropped_not_selected_mm3 = 0;
  /// Components sorted by decreasing volume.
  std::vector<ComponentInfo> components;
  std::size_t cavity_voxels_filled = 0;
  BodyMaskStats body;
  ChanVeseSummary chan_vese;
  double seconds = 0;
  std::vector<std::string> warnings;
};

struct SegmentResult {
  Mask mask;  ///< 1 = selected bone, 0 = background; the volume's grid
  /// Chan–Vese φ per voxel (pixels, >= 0 inside), same layout as the volume; empty for
  /// Method::threshold. φ >= 0 exactly where mask == 1: where the selection dropped a voxel or
  /// cavity filling added one, φ was set to −1 / +1. Outside a slice's band φ = −init_clip_px.
  /// No re-initialisation: |φ| grows away from the contour, only its zero level is meaningful.
  std::vector<float> level_set;
  SegmentReport report;
};

/// Segments bone in a CT volume (see the file comment for the steps).
/// \throws InvalidParameter if params are invalid or the seed point of Selection::at_point
///   is outside the volume or farther than seed_search_mm from any bone voxel.
/// \throws InvalidInput if the volume is invalid.
SegmentResult segment(const Volume& volume, const SegmentParams& params = {});

/// Body mask parameters (a subset of SegmentParams).
struct BodyMaskParams {
  double threshold = std::numeric_limits<double>::quiet_NaN();  ///< see SegmentParams::body_threshold
  double bone_threshold = 200.0;  ///< used by the automatic threshold of raw volumes
  double opening_mm = 3.0;        ///< see SegmentParams::body_opening_mm
  double min_part_mm2 = 1500.0;   ///< see SegmentParams::body_min_part_mm2
};

/// The patient's body outline per slice: `value > threshold`, opened with an elliptic disc of
/// radius opening_mm, the largest 8-connected 2-D component plus the other large, mostly
/// soft-tissue components (min_part_mm2: arms), holes filled. Slices in parallel.
/// A couch or table joined to the body only through air (or thin pads removed by the opening)
/// is not part of it.
/// \throws InvalidInput if the volume is invalid.
Mask body_mask(const Volume& volume, const BodyMaskParams& params, BodyMaskStats* stats = nullptr);

const char* to_string(Method method);
const char* to_string(Selection selection);
const char* to_string(ComponentFate fate);

/// The report as JSON (components: the 50 largest; per-slice Chan–Vese statistics included).
nlohmann::json to_json(const SegmentReport& report);

}  // namespace ctmesh::segment
