#pragma once
/// \file image_fit.h
/// Stage H0: the surface fitted to the grey values through a model of the scanner. A threshold
/// finds where the blurred image crosses the mid-value, and where bone is thin (a rod or a
/// plate narrower than a few σ of the point spread function) or strongly curved that crossing
/// lies far inside the true surface: the blurred profile of a 1 mm process never reaches the
/// bone level, so its mid-value contour is narrow or missing. The first-order shift of stage
/// F2 (pointcloud/blur.h, σ²H) assumes an isolated edge and cannot restore it.
///
/// This stage inverts the imaging model instead (analysis by synthesis). The solid bounded by
/// the mesh is voxelised on a fine grid, blurred by the edge's Gaussian (the PSF with the
/// pixel's and the slice's box) and sampled at the voxel centres: the predicted image
/// a + b·B(v), with the tissue level a and the bone contrast b fitted by least squares over the
/// voxels near the surface. The vertices then move along their normals by the displacement
/// that best explains the residual image − prediction (Gauss–Newton, the Jacobian of B(v) with
/// respect to a vertex's normal shift being its area times the Gaussian at v), against a
/// penalty on the surface's roughness that is weaker where the edge is not an isolated one
/// (thin bone, creases); a few such linearisations. The model
/// assumes a homogeneous bone level near the surface, which holds for cortical bone imaged at
/// a resolved blur; it runs only when the PSF is known (`--psf-sigma-mm S` or `auto`).

#include "core/mesh.h"
#include "core/volume.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <limits>
#include <string>
#include <vector>

namespace ctmesh::imagefit {

/// Parameters of fit_to_image(). Lengths in mm, grey values in the volume's units (HU).
struct ImageFitParams {
  /// Standard deviation (mm) of the edge's in-plane Gaussian blur: the PSF together with the
  /// pixel's box (pointcloud::PsfEstimate::sigma_mm measures exactly this). > 0 to run; 0
  /// (default) returns the input.
  double sigma_mm = 0.0;
  /// Standard deviation along the slice axis (mm), the PSF with the slice profile's box
  /// (PsfEstimate::sigma_axial_mm); < 0 (default) = sigma_mm.
  double sigma_axial_mm = -1.0;
  /// Grey value of tissue a and of bone a + b near the surface (volume units). NaN (default):
  /// fitted by least squares over the band with the surface, at every linearisation. Where all
  /// the bone is thinner than the blur the image cannot tell a thin bright structure from a
  /// thicker dimmer one, so give the levels when they are known. *Measured* (realistic
  /// phantoms, seeds 1–3): fitted levels against the medians of the blurred-step fits of
  /// pointcloud::estimate_psf(): vertebra volume +0.01…+0.06 % (+0.05…+0.13 %), max distance
  /// 0.193–0.196 mm (0.194–0.199); on a disc 1.4 mm thick every step fit sees the blurred peak
  /// (bone 999 HU of 1200) and the disc came out +14 % (−17 % fitted, −19 % without the stage).
  double tissue_level = std::numeric_limits<double>::quiet_NaN();
  double bone_level = std::numeric_limits<double>::quiet_NaN();
  /// Linearisations (outer Gauss–Newton iterations), >= 1. Default 4.
  int iterations = 4;
  /// Conjugate-gradient iterations per linearisation, >= 1. Default 40.
  int solver_iterations = 40;
  /// Weight λ of the roughness penalty Σ w_i ũ_i², relative to the mean diagonal of the data
  /// term and scaled by (relative noise / 0.05)², >= 0. ũ_i is the surface's roughness at vertex
  /// i: the normal component of its umbrella vector (position minus the mean of its
  /// neighbours) less that umbrella smoothed over roughness_passes rings, so a surface whose
  /// curvature varies smoothly costs nothing. The penalty acts on the surface, not on the
  /// displacement: it also removes the noise the earlier stages left. Default 300. *Measured*
  /// (issue #3, realistic phantoms σ 0.5 mm, 60 HU, 1 mm slices, `--psf-sigma-mm auto`, seed 2):
  /// a membrane penalty on the displacement instead gave the vertebra 4.52–4.70° and the sphere
  /// 3.1–3.9° for any weight (the displacement's noise or the thin parts' correction is lost);
  /// this penalty at 30 / 100 / 300 / 1000 / 3000: sphere 3.62 / 2.45 / 1.94 / 1.79 / 1.88°,
  /// vertebra 4.91 / 4.30 / 4.19 / 4.28 / 4.44°.
  double smoothness = 300.0;
  /// Smoothing passes (1-ring means) of the umbrella that the roughness is measured against,
  /// >= 0. Default 3.
  int roughness_passes = 3;
  /// Where the edge is not an isolated one — the blurred solid B at the vertex differs from ½
  /// by more than regular_edge_tolerance, as on thin bone (B < ½) and in concave creases (B > ½)
  /// — the roughness weight w_i falls from 1 towards this, in (0, 1]:
  /// w = irregular + (1 − irregular) exp(−((B − ½)/tolerance)²). Defaults 0.1 and 0.02.
  /// *Measured* (vertebra, seeds 1–3): tolerance 0.05 → 0.03 → 0.02 took the largest distance
  /// from 0.204–0.219 to 0.201–0.208 and 0.194–0.199 mm (a concave crease and a small knob of
  /// the phantom), normals 4.01–4.18 → 3.99–4.16°; the sphere 1.94–2.1 → 2.3–2.4°, the torus
  /// 2.9–3.0 → 3.1–3.2°. An irregular weight of 0.05 cost the vertebra 0.1°.
  double irregular_weight = 0.1;
  double regular_edge_tolerance = 0.02;
  /// Weight of the penalty Σ d_i² that keeps vertices the image does not determine in place,
  /// relative to the mean diagonal of the data term, >= 0. Default 0.01.
  double damping = 0.01;
  /// Bound of a vertex's total displacement along its normal (mm), > 0. Default 0.6 mm.
  double max_shift_mm = 0.6;
  /// A step never takes a triangle below this radius ratio (2 r_in / r_circ) unless it was
  /// below it before: the vertices of such a face take half their step, again while it is
  /// still below, at last none; in [0, 1). Default 0.3, issue #3's minimum. *Measured* (realistic vertebra, seed 6): without it
  /// the fit left a face of 0.17 on a thin plate (0.38 before the stage).
  double min_radius_ratio = 0.3;
  /// Before a step is held back, the vertices of the faces it leaves below min_radius_ratio
  /// glide in their tangent planes toward their 1-ring's centroid, half a step per pass, for at
  /// most this many passes (0 = never), in [0, 100]. Default 5. *Measured* (realistic vertebra,
  /// seed 4): without it the guard held a transverse process's tip 0.39 mm short (0.21 mm with
  /// it); 20 passes instead of 5 changed no seed for the better.
  int relax_passes = 5;
  /// Voxels within this many σ of a vertex enter the fit, > 0. Default 3.
  double band_sigmas = 3.0;
  /// Step of the fine grid the solid is voxelised on (mm): 0 (default) = σ/3; else > 0.
  /// *Measured* (vertebra, seeds 1–3): σ/2 takes the stage from 2.8 to 1.3 s and costs
  /// 0.002–0.006 mm of the largest distance; σ/1.5 cost 0.03 mm and 0.13°.
  double fine_step_mm = 0.0;
  /// At most this many fine cells over all the shells' grids (the step is widened instead), > 0.
  std::size_t max_fine_cells = 120'000'000;
  /// Voxels above this grey value that the mesh does not enclose (neighbouring bone the
  /// selection left out) exclude the voxels within the band of them from the fit; NaN (default)
  /// = none excluded.
  double foreign_above = std::numeric_limits<double>::quiet_NaN();
  /// Side of the cubic regions (mm) over which the model is checked before the fit, > 0.
  /// Default 16 mm: a few σ of blur and several pixels across, small enough that one region
  /// rarely holds two kinds of tissue or bone. See docs/image_fit.md.
  double region_mm = 16.0;
  /// A region with fewer band voxels is not judged, and its vertices stay where they are, >= 1.
  /// Default 200 (the levels' standard error is then below a tenth of the spread).
  std::size_t min_region_voxels = 200;
  /// The model — one tissue level a and one bone level a + b near the surface — fits a region
  /// when, with a and b fitted in the region alone, the grey values on the tissue side (blurred
  /// solid < 0.05) and on the bone side (> 0.95) spread about their level by at most this
  /// fraction of b (RMS / b), in (0, 1]. Default 0.15: three times the realistic phantoms'
  /// noise (60 HU over 1160 HU), far below what two tissues (air and brain on the two sides of
  /// a skull) or cancellous bone behind a thin cortex give.
  double max_level_spread = 0.15;
  /// Against the image's noise, measured in the region from the differences of neighbouring
  /// voxels on one side of the edge (1.4826 MAD / √2): each side's spread about its level and
  /// the residual over all the region's voxels may be at most this many times the noise, >= 1.
  /// Default 2: on the realistic phantoms the ratios are 1.0–1.1 (white noise); a second
  /// tissue, a level that drifts, a wrong blur or a surface off the edge raise them. The noise
  /// counts as at least 3 % of the contrast (the model's own error on a noiseless image); where
  /// fewer than 20 neighbour pairs measure it, max_level_spread alone decides.
  double max_noise_ratio = 2.0;
  /// The fit uses one pair of levels, so a region must also show the same ones: its tissue
  /// level a, and its bone level a + b where it shows one, within this fraction of the
  /// reference contrast from the reference levels (the voxel-weighted medians over the regions
  /// whose sides are each one level), in (0, 1]. Default 0.15, as max_level_spread.
  double max_level_offset = 0.15;
  /// The fit is not applied when it would change the enclosed volume by more than this fraction
  /// of it (the mesh comes back unchanged, with the reason), > 0. Default 0.05: restoring the
  /// thin bone of a whole scan is a few per cent at most; beyond that the fit rewrites the
  /// segmentation rather than refining its edge (figures in docs/image_fit.md).
  double max_volume_change = 0.05;
  /// \throws InvalidParameter naming the bad field.
  void validate() const;
};

/// What fit_to_image() found in one region (ImageFitParams::region_mm) before fitting.
struct ImageFitRegion {
  double centre_mm[3] = {0, 0, 0};  ///< centre of the region's cube (grid frame, mm)
  std::size_t voxels = 0;           ///< band voxels in it
  double tissue_level = 0;          ///< a, fitted in the region
  double bone_contrast = 0;         ///< b, fitted in the region
  double tissue_spread = 0;         ///< RMS of the tissue side about a, over b
  double bone_spread = 0;           ///< RMS of the bone side about a + b, over b
  double residual = 0;              ///< RMS of value − (a + b B) over all its voxels, over b
  double noise = 0;                 ///< the image's noise measured in it, over b (0: not measured)
  bool fitted = false;              ///< the model fits: its vertices take part in the fit
  std::string refused_because;      ///< why not, when fitted is false
  std::size_t vertices = 0;         ///< mesh vertices in the region
  double mean_shift_mm = 0;         ///< their mean displacement along the normal (0 where not fitted)
};

/// What fit_to_image() did.
struct ImageFitReport {
  bool run = false;                   ///< sigma_mm > 0 and the fit could be set up
  std::string skipped_because;        ///< why not, when sigma_mm > 0 and run is false
  double sigma_mm = 0;
  double sigma_axial_mm = 0;
  double fine_step_mm = 0;
  std::size_t fine_cells = 0;         ///< summed over the shells' grids
  std::size_t shells = 0;             ///< edge-connected shells, one fine grid each
  std::size_t band_voxels = 0;        ///< voxels in the fit
  std::size_t excluded_voxels = 0;    ///< near foreign bone (foreign_above)
  std::size_t jacobian_entries = 0;
  int iterations = 0;                 ///< linearisations whose step was taken
  double smoothness_used = 0;         ///< smoothness × the noise factor (last linearisation)
  bool levels_fitted = false;         ///< tissue and bone levels fitted (not given)
  double tissue_level = 0;            ///< a (last linearisation)
  double bone_contrast = 0;           ///< b
  double rms_residual_before = 0;     ///< image − prediction over the band, first linearisation
  double rms_residual_after = 0;      ///< the same for the final mesh
  double mean_shift_mm = 0;           ///< mean signed displacement (positive = outward)
  double mean_abs_shift_mm = 0;
  double max_abs_shift_mm = 0;
  std::size_t shifts_clamped = 0;     ///< vertices at max_shift_mm
  std::size_t vertices_held = 0;      ///< vertex moves held back by min_radius_ratio (summed over the steps)
  std::size_t vertices_relaxed = 0;   ///< tangential glides of relax_passes (summed over the passes and steps)
  double volume_change_mm3 = 0;       ///< enclosed volume after − before
  /// The regions judged (ImageFitParams::region_mm); only those with `fitted` take part.
  std::vector<ImageFitRegion> regions;
  std::size_t regions_fitted = 0;
  std::size_t vertices_free = 0;      ///< vertices in fitted regions (the others stay where they are)
  /// The fit ran but was not applied: it would have changed the volume by more than
  /// max_volume_change (the mesh is the input); volume_change_mm3 is what it would have done.
  bool refused = false;
  /// One line for the user: where the fit ran, what it changed, and why (or why not).
  std::string why;
  double seconds = 0;
};
nlohmann::json to_json(const ImageFitReport& report);

struct ImageFitResult {
  TriangleMesh mesh;  ///< same connectivity, vertices moved along their normals
  ImageFitReport report;
};

/// Moves the vertices of `mesh` (closed, outward, in the grid frame of `volume`, mm) along
/// their area-weighted normals so that the solid it bounds, imaged by the model above,
/// reproduces the grey values of `volume` near the surface. Deterministic (the result does not
/// depend on the number of threads). `mask`, when given with foreign_above, marks the voxels
/// the selection kept (nonzero): voxels above foreign_above outside it are foreign bone.
/// \throws InvalidParameter for bad params.
ImageFitResult fit_to_image(const TriangleMesh& mesh, const Volume& volume, const ImageFitParams& params,
                            const Mask* mask = nullptr);

}  // namespace ctmesh::imagefit
