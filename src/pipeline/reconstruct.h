#pragma once
/// \file reconstruct.h
/// The reconstruction pipeline of the seed paper, stages B–I of ALGORITHMS.md §1:
/// segmentation → sub-pixel contours + gap / cap samples → normals → bilateral filter →
/// marching-cubes carrier → spherical cover + connectivity (+ optimisation) → (where the PSF is
/// known) fit to the grey values through the imaging model → local repair of
/// what the optimisation left (only when the mesh fails the gate) → validity check.
/// One call chains the stages and gathers their reports; the mesh comes back in the LPS
/// patient frame.

#include "check/check_mesh.h"
#include "core/mesh.h"
#include "core/point_cloud.h"
#include "core/volume.h"
#include "imagefit/image_fit.h"
#include "interp/resample_slices.h"
#include "mc/marching_cubes.h"
#include "pointcloud/bilateral.h"
#include "pointcloud/blur.h"
#include "pointcloud/contours.h"
#include "pointcloud/normals.h"
#include "repair/repair.h"
#include "segment/segment.h"
#include "surface/reconstruct_surface.h"

#include <nlohmann/json_fwd.hpp>

#include <string>
#include <vector>

namespace ctmesh::pipeline {

/// Parameters of run_reconstruction(): one struct per stage plus the derived-value switches.
struct ReconstructParams {
  segment::SegmentParams segment;        ///< stage B (threshold 200 HU by default)
  /// Stage C. `source` and `iso_value` are overridden when `contour_source_auto` is true.
  pointcloud::ContourParams contours;
  /// true (default): contours on the grey values at the segmentation threshold for
  /// Method::threshold, on the Chan–Vese level set for Method::chan_vese (ALGORITHMS.md §4.1).
  bool contour_source_auto = true;
  pointcloud::NormalParams normals;      ///< stage E
  pointcloud::BilateralParams bilateral; ///< stage F (curvature-compensated by default)
  bool use_bilateral = true;             ///< run stage F (default true; false for ablations)
  /// true (default): σ_c = sigma_c_px · h and σ_s = sigma_s_px · h with h the in-plane pixel
  /// spacing (§7.3, the paper's 3 and 2 read as pixels); false: use bilateral.sigma_*_mm as given.
  bool bilateral_sigmas_from_pixels = true;
  double sigma_c_px = 3.0;  ///< > 0, used when bilateral_sigmas_from_pixels
  double sigma_s_px = 2.0;  ///< > 0, used when bilateral_sigmas_from_pixels
  /// Stage F2: outward shift of the points by σ² H for a scanner PSF of standard deviation
  /// blur.psf_sigma_mm (pointcloud/blur.h): given (> 0), or 0 (default) = as psf_mode decides.
  pointcloud::BlurParams blur;
  /// true (default): stage F2 also compensates the slice profile, a box of the slice thickness
  /// along the slice axis; blur.slice_thickness_mm is the volume's mean slice step unless it is
  /// given (> 0). Like the PSF, it moves a threshold's edge inward where the surface is curved
  /// across the slices (by w²κ/24 on a cylinder lying in the slice plane: 0.044 mm for the
  /// vertebra phantom's 0.95 mm processes at 1 mm slices). false: only the PSF. Not applied with
  /// a compensated PSF estimate, whose axial σ includes the slice profile. *Measured* (vertebra phantom,
  /// 1 mm slices, 20 HU): distance to the truth mean 0.026 → 0.024 mm, RMS 0.036 → 0.033 mm,
  /// area −0.35 → −0.00 %.
  bool slice_profile = true;
  /// Where blur.psf_sigma_mm is 0, whether the PSF is measured from the grey values
  /// (pointcloud::estimate_psf()) and compensated (stage F2 and the fit H0): the estimate then
  /// replaces blur.psf_sigma_mm and blur.psf_sigma_axial_mm. A σ > 0 in blur.psf_sigma_mm is
  /// used as given, whatever the mode.
  enum class PsfMode {
    off,           ///< no estimate, no compensation of the PSF (the slice profile still, see slice_profile)
    when_blurred,  ///< (default) estimated; compensated where the in-plane σ is at least psf_min_blur_px pixels
    always,        ///< estimated and compensated wherever the estimate succeeds (`--psf-sigma-mm auto`)
  };
  /// Default when_blurred. *Measured* (issue #3): the realistic phantoms (PSF 0.5 mm at 0.352 mm
  /// pixels) measure σ 0.50–0.51 mm = 1.4 pixels, and without the compensation a threshold
  /// takes 1.1 % of the vertebra's volume and 2.7 % of its area, its largest distance 0.54–0.61 mm
  /// and 5.2–5.35° of normal error (all outside the realistic targets; with it every target
  /// holds, except the largest distance at 5 of 9 vertebra seeds); the 20 HU phantoms (no PSF: the pixel's box alone,
  /// 0.29 pixel), vtk_headsq, TotalSegmentator (0.49 mm = 0.5 pixel) and LIDC2 measure less than
  /// a pixel and are not compensated. Compensating TotalSegmentator anyway (`always`) moves its
  /// volume +0.70 % off MC's and costs two handles.
  PsfMode psf_mode = PsfMode::when_blurred;
  /// The in-plane σ, in pixels, from which when_blurred compensates, > 0. Default 1.
  double psf_min_blur_px = 1.0;
  pointcloud::PsfEstimateParams psf_estimate;
  /// Carrier for the connectivity (§9): marching cubes of the selected mask. Its threshold
  /// and mode are set by the pipeline (mask input: level 0.5).
  mc::McParams carrier;
  surface::SurfaceParams surface;  ///< stages G + H
  /// Stage H0: fit the surface to the grey values through the imaging model
  /// (imagefit/image_fit.h), where the PSF is known: estimated and compensated (psf_mode, its σ
  /// as measured) or given (blur.psf_sigma_mm, with the pixel's box in-plane and the slice
  /// profile's along the slices). Without a PSF it does not run. Default true. *Measured*
  /// (issue #3, realistic phantoms, σ 0.5 mm, 60 HU, 1 mm slices, `--psf-sigma-mm auto`,
  /// seeds 1–3): see README, "Realistic imaging".
  bool image_fit = true;
  /// Parameters of stage H0; sigma_mm and sigma_axial_mm are set by the pipeline.
  imagefit::ImageFitParams image_fit_params;
  /// true (default): T_a = 3 when the mean slice step <= 0.6 mm, else 2 (§14 [P]); false: as given.
  bool t_a_from_slice_step = true;
  /// Stage H2: when the mesh fails the fem gate's structural rules (or has faces below
  /// repair.min_radius_ratio or repair.min_angle_deg), repair::repair_mesh() fixes them locally — cap flips and edge
  /// collapses, removal and re-filling of folds. On the phantoms nothing is left to fix and the
  /// mesh is unchanged; on real CT (thin ribs at 1.4–2.5 mm voxels) the optimisation leaves a few
  /// hundred faces of a 200 k mesh to it (*measured* on LIDC2, see issue #3). Default true.
  bool repair_defects = true;
  /// Parameters of stage H2. Defaults of the pipeline: the fem profile (near self-intersections
  /// too, so that the mesh can go to TetGen), min_radius_ratio = 0.1 and min_angle_deg = 5, the
  /// fem gate's shape bounds, and shape_radius_ratio = 0.3 (issue #3's minimum): faces below it
  /// get the fixes that keep the topology, never a removal. *Measured*: with min_radius_ratio =
  /// 0.3 instead (such faces cut out where nothing else fixes them) LIDC2 kept 947 of its 953
  /// handles (951 with the shape pass); on the realistic phantoms the fit's output had faces of
  /// ρ 0.13–0.28 (sphere seed 2, vertebra seed 5), 0.33–0.57 after the pass.
  repair::RepairParams repair = default_repair_params();
  /// Selected voxels above this value (HU volumes only) are reported as metal in
  /// ReconstructReport::warnings: implants and dental fillings are meshed as bone, and their
  /// streaks distort the bone surface near them. Default 2500 HU (cortical bone stays below
  /// ~2000 HU at 120 kV; titanium reads ~3000 and more).
  double metal_hu = 2500.0;
  /// A stage that moves the enclosed volume by more than this fraction of the volume before it
  /// gets a line in ReconstructReport::warnings, > 0. Default 0.02: twice the 1 % volume target
  /// of the phantoms, so that only a change a user must look at is printed.
  double volume_change_warn_fraction = 0.02;
  bool run_check = true;          ///< stage I: check::check_mesh() on the final mesh (default true)
  check::CheckParams check;       ///< stage I parameters

  // --- Thick slices (issue #25; src/interp) -------------------------------------------------
  /// Stage A2: where the slice step exceeds slice_interp_params.min_step_px pixels, the volume
  /// is resampled between the slices by shape-based interpolation with partial-volume heights
  /// (interp/resample_slices.h) and the pipeline runs on the resampled grid with field_linear gap heights and no PSF /
  /// slice-profile compensation or image fit (the resampled values are a distance encoding,
  /// not an image). Default false: on the 3 and 5 mm phantoms it lowers the terrace index but
  /// takes every surface farther from the truth and loses bone thinner than two slabs
  /// (docs/thick_slices.md).
  bool slice_interp = false;
  interp::ResampleParams slice_interp_params;  ///< threshold set by the pipeline (segment.threshold)

  /// \throws InvalidParameter naming the first bad field (of this struct or a stage's struct).
  void validate() const;
  static repair::RepairParams default_repair_params();
};

/// Per-stage reports, counts and times.
struct ReconstructReport {
  segment::SegmentReport segment;
  pointcloud::ContourReport contours;
  pointcloud::NormalReport normals;
  pointcloud::BilateralReport bilateral;
  bool bilateral_run = false;
  double sigma_c_mm = 0, sigma_s_mm = 0;  ///< bilateral widths used
  pointcloud::BlurReport blur;            ///< stage F2 (run = false when off)
  bool psf_estimated = false;             ///< the PSF was measured (psf_mode, no σ given)
  pointcloud::PsfEstimate psf_estimate;   ///< what it measured
  /// The measured PSF is compensated (stages F2 and H0); false where it was not measured, the
  /// estimate failed, or (when_blurred) its σ is below psf_min_blur_px pixels.
  bool psf_compensated = false;
  /// Why a measured PSF is not compensated (empty when it is, or was not measured).
  std::string psf_not_compensated_because;
  mc::McReport carrier;
  /// Genus summed over the carrier's shells: what the output's genus should be (§9); −1 when a
  /// carrier shell has none (not closed, manifold and oriented).
  int carrier_genus = -1;
  surface::SurfaceReport surface;
  double t_a = 0;                         ///< T_a used
  imagefit::ImageFitReport image_fit;     ///< stage H0 (run = false when off)
  bool check_run = false;
  check::CheckReport check;               ///< of the final mesh (patient frame)
  int genus = -1;                         ///< genus summed over the final mesh's shells (check run; −1 when one has none)
  std::size_t points_raw = 0;             ///< after stage C
  std::size_t points_filtered = 0;        ///< after stages E + F (input of the cover)
  std::size_t vertices = 0, triangles = 0;
  std::size_t tiny_shells_dropped = 0;    ///< output shells below the gate's tiny-shell volume, removed
  bool repair_run = false;                ///< stage H2 ran (the mesh failed the gate before it)
  repair::RepairReport repair;            ///< what stage H2 changed
  bool mirrored_grid = false;             ///< winding flipped when mapping to the patient frame
  double value_min = 0, value_max = 0;    ///< the volume's grey-value range (volume units)
  std::size_t metal_voxels = 0;           ///< selected voxels above ReconstructParams::metal_hu (HU volumes)
  double metal_max_hu = 0;                ///< their largest value
  /// Enclosed volume (mm³) after the surface stages G + H, after the image fit H0 and at the end
  /// (after the tiny shells and the repair H2): where the volume moved and by how much.
  double volume_surface_mm3 = 0, volume_image_fit_mm3 = 0, volume_final_mm3 = 0;
  /// What a user must know, one line each, printed on stderr by the CLI (unless --quiet) and
  /// kept here: the segmentation's warnings, a threshold at the edge of the value range, metal,
  /// a stage that moved the volume by more than volume_change_warn_fraction, a fit refused.
  std::vector<std::string> warnings;
  interp::ResampleReport slice_interp;    ///< stage A2 (resampled = false when it did not run)
  double seconds_segment = 0, seconds_points = 0, seconds_normals = 0, seconds_bilateral = 0, seconds_blur = 0,
         seconds_carrier = 0, seconds_surface = 0, seconds_image_fit = 0, seconds_repair = 0, seconds_check = 0, seconds_total = 0;
};
nlohmann::json to_json(const ReconstructReport& report);

struct ReconstructResult {
  TriangleMesh mesh;              ///< LPS patient frame, mm, counter-clockwise seen from outside
  PointCloud points;              ///< filtered oriented points, grid frame (input of the cover)
  Mask mask;                      ///< the selected segmentation (stage B), the volume's grid (the resampled one after stage A2)
  ReconstructReport report;
};

/// Runs the whole reconstruction on a CT volume.
/// \throws InvalidParameter for bad params; InvalidInput for an invalid volume or when the
///         segmentation selects nothing (no bone above the threshold).
ReconstructResult run_reconstruction(const Volume& volume, const ReconstructParams& params = {});

}  // namespace ctmesh::pipeline
