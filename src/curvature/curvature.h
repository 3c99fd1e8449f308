#pragma once
/// \file curvature.h
/// Per-vertex mean curvature (cotangent Laplace–Beltrami with mixed Voronoi areas, Meyer,
/// Desbrun, Schröder, Barr 2003; ALGORITHMS §12.4), per-vertex radius-ratio quality, and the
/// colour maps that turn either into per-vertex colours for the exporters (glTF COLOR_0, PLY,
/// OBJ). Works on the plain TriangleMesh (mm, counter-clockwise seen from outside).

#include "core/mesh.h"

#include <nlohmann/json_fwd.hpp>

#include <array>
#include <cstddef>
#include <vector>

namespace ctmesh::curvature {

/// Parameters of mean_curvature().
struct CurvatureParams {
  /// Fraction of the interior vertices clipped at each end when choosing the colour range
  /// [lo_per_mm, hi_per_mm] (robust against the few spikes of a noisy mesh), [0, 0.5). Default 0.02
  /// (2nd and 98th percentiles). It does not change the per-vertex values.
  double clamp_percentile = 0.02;
  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// Statistics of mean_curvature() over the interior vertices (not on a boundary edge, with a
/// positive mixed area). All zero when there is no such vertex.
struct CurvatureReport {
  double min_per_mm = 0.0;   ///< smallest H, 1/mm
  double max_per_mm = 0.0;   ///< largest H, 1/mm
  double mean_per_mm = 0.0;  ///< mean of H over the vertices (not area weighted), 1/mm
  double lo_per_mm = 0.0;    ///< clamp_percentile quantile of H: lower end of the colour range, 1/mm
  double hi_per_mm = 0.0;    ///< (1 − clamp_percentile) quantile: upper end of the colour range, 1/mm
  std::size_t boundary_vertices = 0;  ///< vertices on a boundary, non-manifold or inconsistently oriented edge, or with zero mixed area (H set to 0)
};

/// Per-vertex mean curvature and its statistics.
struct CurvatureResult {
  std::vector<double> mean_curvature_per_mm;  ///< H per vertex, 1/mm; 0 on excluded vertices
  CurvatureReport report;
};

/// Mean curvature H per vertex: Δx = (1 / 2A_mixed) Σ_j (cot α_ij + cot β_ij)(x_j − x_i) = −2H n,
/// H = ½‖Δx‖ signed by the area-weighted vertex normal: positive where the surface is convex seen
/// from outside (a sphere of radius r gives 1/r, a cylinder 1/(2r), a plane 0); flipping the
/// winding flips the sign. Faces with an invalid index or zero area are skipped; vertices on a
/// boundary or non-manifold edge get H = 0 and are counted in boundary_vertices.
/// Linear time. \throws InvalidParameter if `params` is out of range.
CurvatureResult mean_curvature(const TriangleMesh& mesh, const CurvatureParams& params = {});

/// Colour maps of colour_map().
enum class ColourMap {
  diverging,   ///< blue – white – red, white at 0, symmetric scale max(|lo|, |hi|): curvature
  sequential,  ///< dark purple – blue – green – yellow (viridis-like) from lo to hi: quality
};

/// One colour per value, linear RGB in [0, 1] (the glTF COLOR_0 convention). Values outside
/// [lo, hi] are clamped; NaN values give mid grey. For `diverging` only the scale
/// max(|lo|, |hi|) matters (0 gives white everywhere).
/// \throws InvalidParameter if lo or hi is not finite, or lo > hi.
std::vector<std::array<float, 3>> colour_map(const std::vector<double>& values, double lo, double hi, ColourMap map);

/// Per-vertex quality: the mean radius ratio ρ (check::radius_ratio, ALGORITHMS §12.3) of the
/// faces incident to the vertex, in [0, 1]; 0 for a vertex without a valid face.
std::vector<double> vertex_radius_ratio(const TriangleMesh& mesh);

nlohmann::json to_json(const CurvatureReport& report);

}  // namespace ctmesh::curvature
