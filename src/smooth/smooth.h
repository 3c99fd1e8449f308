#pragma once
/// \file smooth.h
/// Baseline mesh smoothers of the evaluation (ALGORITHMS §11.2–11.5): Laplacian (uniform or
/// cotangent weights), Taubin λ|μ, HC-Laplacian (Vollmer, Mencl, Müller 1999) and Fleishman's
/// bilateral mesh denoising (Fleishman, Drori, Cohen-Or 2003). They exist to be compared with
/// the reconstruction (`ctmesh compare`), so they follow the published forms literally: no
/// volume rescaling, no feature detection.
///
/// All methods move vertices only (the connectivity is kept), with Jacobi updates (every vertex
/// of one step reads the positions of the previous step), parallel over vertices with TBB and
/// deterministic. Neighbours are the vertices sharing an edge with a vertex, taken from the
/// triangle list (any mesh works; boundary vertices are smoothed like interior ones, isolated
/// vertices stay put).

#include "core/mesh.h"

#include <nlohmann/json_fwd.hpp>

#include <string>

namespace ctmesh::smooth {

/// Which smoother smooth_mesh() runs.
enum class Method {
  laplacian,  ///< x ← x + λ (mean_w(N(x)) − x), ALGORITHMS §11.2
  taubin,     ///< a λ step then a μ step per iteration, §11.3
  hc,         ///< HC-Laplacian, §11.4
  bilateral,  ///< Fleishman bilateral mesh denoising, §11.5
};

/// Weights of the umbrella operator mean_w(N(i)) = Σ w_ij x_j / Σ w_ij (laplacian, taubin, hc).
enum class Weights {
  uniform,    ///< w_ij = 1 (the umbrella operator)
  /// w_ij = ½ (cot α_ij + cot β_ij) of the two angles opposite edge ij, recomputed from the
  /// current positions every step; negative sums are clamped to 0 (obtuse pairs), and a vertex
  /// whose weights are all 0 falls back to uniform weights.
  cotangent,
};

/// "laplacian" | "taubin" | "hc" | "bilateral".
const char* to_string(Method method);
/// "uniform" | "cotangent".
const char* to_string(Weights weights);
/// Inverse of to_string(Method). \throws InvalidParameter for an unknown name.
Method parse_method(const std::string& name);
/// Inverse of to_string(Weights). \throws InvalidParameter for an unknown name.
Weights parse_weights(const std::string& name);

/// Parameters of smooth_mesh(). Units are part of every field's name.
struct SmoothParams {
  Method method = Method::laplacian;  ///< default laplacian
  /// Iterations, >= 0 (0 returns the input unchanged). Taubin: one iteration = the λ step plus
  /// the μ step (some libraries count each half step). Default 10.
  int iterations = 10;
  Weights weights = Weights::uniform;  ///< laplacian / taubin / hc umbrella weights; default uniform
  /// Laplacian step λ, in (0, 1]. Default 1 (pure neighbour averaging, as in common mesh tools;
  /// the paper's baseline); 0.5 is the damped variant.
  double lambda = 1.0;
  /// Taubin shrinking step λ > 0, default 0.6307 (Taubin 1995, pass band k_PB ≈ 0.1).
  double taubin_lambda = 0.6307;
  /// Taubin inflating step μ < −taubin_lambda, default −0.6732.
  double taubin_mu = -0.6732;
  /// HC α in [0, 1]: pull towards the original positions. Default 0.1.
  double hc_alpha = 0.1;
  /// HC β in [0, 1]: share of the own correction vs the neighbours' mean. Default 0.5.
  double hc_beta = 0.5;
  /// Bilateral spatial width σ_c (mm), >= 0. The neighbourhood is every vertex within 2σ_c,
  /// gathered by breadth-first search over mesh edges (so nearby but unconnected sheets are
  /// excluded). 0 (default) = the mean edge length of the input. §11.5 uses the slice step Δz
  /// (the reproduction script passes it).
  double bilateral_sigma_c_mm = 0.0;
  /// Bilateral range width σ_s (mm), >= 0. 0 (default) = the median over vertices of the
  /// standard deviation of the normal offsets h = n·(q − v) in each neighbourhood, computed once
  /// on the input (§11.5).
  double bilateral_sigma_s_mm = 0.0;

  /// \throws InvalidParameter naming the field when a value is out of its documented range.
  void validate() const;
};

/// What smooth_mesh() did.
struct SmoothReport {
  Method method = Method::laplacian;
  Weights weights = Weights::uniform;
  int iterations = 0;
  std::size_t vertices = 0;
  std::size_t triangles = 0;
  double area_before_mm2 = 0.0;
  double area_after_mm2 = 0.0;
  double volume_before_mm3 = 0.0;     ///< signed, divergence theorem (check/measures.h)
  double volume_after_mm3 = 0.0;
  double max_displacement_mm = 0.0;   ///< max over vertices of |x_out − x_in|
  double mean_displacement_mm = 0.0;  ///< mean over vertices of |x_out − x_in|
  /// Bilateral only: the widths used (derived when the parameter was 0) and the mean
  /// neighbourhood size of the first iteration.
  double sigma_c_mm = 0.0;
  double sigma_s_mm = 0.0;
  double mean_neighbourhood = 0.0;
  double seconds = 0.0;
  /// Relative volume change (after / before − 1); 0 when the input volume is 0.
  double volume_change() const { return volume_before_mm3 != 0.0 ? volume_after_mm3 / volume_before_mm3 - 1.0 : 0.0; }
  /// Relative area change.
  double area_change() const { return area_before_mm2 != 0.0 ? area_after_mm2 / area_before_mm2 - 1.0 : 0.0; }
};

struct SmoothResult {
  TriangleMesh mesh;  ///< same triangles as the input, moved vertices
  SmoothReport report;
};

/// Smooths `mesh` with params.method (see the file comment and ALGORITHMS §11).
/// \throws InvalidParameter if params.validate() fails.
/// \throws InvalidInput if a triangle has an out-of-range or repeated index or a vertex is not finite.
SmoothResult smooth_mesh(const TriangleMesh& mesh, const SmoothParams& params = {});

nlohmann::json to_json(const SmoothParams& params);
nlohmann::json to_json(const SmoothReport& report);

}  // namespace ctmesh::smooth
