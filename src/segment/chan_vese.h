#pragma once
/// \file chan_vese.h
/// Chan–Vese "active contours without edges" on one 2-D image (ALGORITHMS.md §3).

#include <cstddef>

namespace ctmesh::segment {

/// Parameters of chan_vese_2d(). Defaults are the seed paper's values, which refer to
/// intensities on the 8-bit scale [0, 255] (ALGORITHMS.md §3.3): mu and dt scale with the
/// square of the intensity scale, so on [0, 1] intensities the same flow is
/// mu = 0.1, dt = 0.01 * 255² ≈ 650 (test ChanVese.ScalingIdentity checks this).
struct ChanVeseParams {
  double lambda1 = 1.0;              ///< weight of the inside fit ∫(u − c1)², >= 0 (paper: 1)
  double lambda2 = 7.0;              ///< weight of the outside fit ∫(u − c2)², >= 0 (paper: 7, bone)
  double mu = 0.1 * 255.0 * 255.0;   ///< length weight, intensity² × pixel units, >= 0 (paper: 0.1·255²)
  double nu = 0.0;                   ///< area weight (same units as mu per pixel), finite (paper: 0)
  double dt = 0.01;                  ///< time step, > 0 (paper: 0.01 on the 8-bit scale)
  int iterations = 120;              ///< maximum number of Gauss–Seidel sweeps, >= 1 (paper: 120)
  double epsilon_px = 1.0;           ///< width of the regularised delta δ_ε(φ) = ε/(π(ε²+φ²)), pixels, > 0
  double eta = 1e-8;                 ///< guard inside the curvature coefficients 1/√(η + ...), > 0
  /// Stop when the RMS per-pixel change of φ over a sweep is <= tolerance (pixels), after at
  /// least 2 sweeps. Default 1e-3 (Getreuer's reference code); 0 runs exactly `iterations`
  /// sweeps as the paper does. >= 0.
  double tolerance_px = 1e-3;
  /// Also stop when no pixel has changed side (φ >= 0 or not) for this many consecutive sweeps.
  /// Default 0 = off (the paper runs a fixed number of sweeps). Without re-initialisation |φ|
  /// keeps growing slowly, so the RMS test alone rarely stops a run early; this one does once
  /// the contour is fixed. >= 0.
  int stable_sweeps = 0;
  /// Throws InvalidParameter naming the field when one is out of range.
  void validate() const;
};

/// What chan_vese_2d() did on one image.
struct ChanVeseSliceStats {
  int iterations = 0;         ///< sweeps run
  double rms_change_px = 0;   ///< RMS change of φ in the last sweep (pixels)
  std::size_t sign_changes = 0;  ///< pixels whose side (φ >= 0 or not) differs from the initial φ
  int last_flip_sweep = 0;    ///< last sweep in which some pixel changed side (0: none ever did)
  double c1 = 0;              ///< final mean intensity inside (φ >= 0), image units
  double c2 = 0;              ///< final mean intensity outside, image units
  bool negated = false;       ///< φ was negated at the end because c1 < c2 (inside = bright)
  double seconds = 0;         ///< wall-clock time of this image
};

/// Evolves the level set `phi` (in/out, φ >= 0 inside, pixel units) of the w × h image `u`
/// (row-major, u[x + w·y]) under the Chan–Vese flow with Getreuer's semi-implicit
/// Gauss–Seidel scheme (Getreuer 2012, "Chan–Vese segmentation", IPOL; ALGORITHMS.md §3.2):
/// pixels are updated in place in raster order, the length term semi-implicitly, the data
/// term explicitly, replicated borders; c1, c2 are recomputed after every sweep (an empty
/// side keeps its previous mean). Afterwards, if c1 < c2, φ is negated (§3.5) so that the
/// inside is the bright region.
/// When `active` is given (w·h flags), only pixels with active != 0 are evolved and enter
/// c1, c2 and the RMS change (a narrow band around the bone); the others keep their φ and act
/// as fixed neighbours.
/// \pre u and phi hold w·h finite values, w, h >= 1.
/// \throws InvalidParameter for invalid params or sizes.
ChanVeseSliceStats chan_vese_2d(const float* u, int w, int h, float* phi, const ChanVeseParams& params = {},
                                const unsigned char* active = nullptr);

}  // namespace ctmesh::segment
