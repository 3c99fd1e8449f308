#pragma once
/// \file spherical_cover.h
/// Stage G: adaptive spherical cover of an oriented point cloud with one
/// auxiliary point per sphere (ALGORITHMS.md §8; Ohtake, Belyaev, Seidel 2005
/// as used by the seed paper).

#include "core/point_cloud.h"

#include <Eigen/Core>
#include <nlohmann/json_fwd.hpp>

#include <cstdint>
#include <vector>

namespace ctmesh::surface {

/// How the local quadric error E(r) is made dimensionless (ALGORITHMS.md §8.4).
enum class ErrorNormalisation : std::uint8_t {
  unit_diagonal = 0,    ///< E = √Q / L², i.e. √Q in coordinates scaled to a unit bbox diagonal (default)
  literal_mm = 1,       ///< E = √Q_mm / L, the formula read literally in millimetres
  mean_normalised = 2,  ///< E = √(Q / Σω) / L, the RMS plane residual relative to L
};

/// How the auxiliary point of a sphere is computed (ALGORITHMS.md §8.3, *measured*).
enum class AuxPointMethod : std::uint8_t {
  mls_height_fit = 0,          ///< weighted quadratic height fit in the tangent frame at the centre (default)
  quadric_pseudo_inverse = 1,  ///< minimiser of the quadric by truncated pseudo-inverse
};

/// Parameters of spherical_cover(). Lengths in mm unless marked relative.
struct CoverParams {
  /// Error threshold T_err of E(r) = T_err, > 0. Default 1e-5 (seed paper, unit-diagonal reading).
  double t_err = 1e-5;
  /// Support factor T_a: the quadric uses points within T_a·r, >= 1. Default 2 (seed paper, Δz = 1 mm).
  double t_a = 2.0;
  /// Smallest radius, mm, > 0. Default 0.3 (ALGORITHMS.md §8.5 *measured*).
  double r_min_mm = 0.3;
  /// Largest radius relative to the bounding-box diagonal L, in (0, 1]. Default 0.05.
  double r_max_rel = 0.05;
  /// Local-feature-size limit: a sphere's radius is at most this fraction of the thickness at
  /// its centre (distance to the nearest of the `thickness_neighbours` nearest points whose
  /// normal faces the other way, n_i·n_j < −0.5), and at least r_min_mm / 2. Triangles longer
  /// than a thin plate is thick let its two sheets cross (*measured* on vtk_headsq, 3.2 mm pixels:
  /// 655 intersecting pairs before untangling without the limit). [0, inf); 0 disables. Default 0.5.
  double max_radius_thickness_rel = 0.5;
  /// Neighbours searched for the thickness, >= 2. Default 32.
  int thickness_neighbours = 32;
  /// Crease limit: a sphere's radius is at most this factor times the distance from its centre
  /// to the third nearest point whose normal the gate (normal_gate_cos) refuses: a crease or
  /// another sheet, which the gated quadric does not see, so that without the limit a flat
  /// face's sphere grows across the edge and its triangles cut the edge off (*measured* on the
  /// TotalSegmentator slab, bones cut square by the first and last slice: radii up to 17 mm,
  /// distance to MC up to 4.1 mm at the rims; with the limit 4.9 mm and 1.8 mm, volume vs MC
  /// −1.83 % → −0.60 %). The third point, not the first, so that one stray normal does not
  /// shrink a sphere. [0, inf); 0 disables. Default 1.
  double max_radius_crease_rel = 1.0;
  /// Shrink factor α: a sphere covers points within α·r, in (0, 1]. Default 1.
  double cover_factor = 1.0;
  /// Normal gate: support points need n_j·n_c > this, in [-1, 1). Default 0.5 (thin plates).
  double normal_gate_cos = 0.5;
  /// Normal gate of the re-projection fits (CoverSolver::fit_near: the optimisation's local
  /// fits, vertex seeds): points need n_j·n_hint > this, in [-1, 1). Default 0.2 (78°): the
  /// other side of a thin plate (n_j·n ≈ −1) stays out, but at the end of a thin process, where
  /// the vertex normal runs along the rod, its sides stay in. *Measured* (issue #3, vertebra
  /// phantom at 1 mm slices, seeds 1–6) with the cover's 0.5: 23 of 40 neighbours refused at a
  /// process tip and an algebraic sphere of radius 2.4 mm on the 0.95 mm tip, max distance
  /// 0.14–0.36 mm; with 0.2: 0.10–0.15 mm, normals 2.75–2.96° → 2.77–2.91°; 0.0 / 0.3 / 0.4:
  /// max 0.13–0.14 / 0.13–0.20 / 0.12–0.25 mm on seeds 1, 3, 5. Sphere and torus unchanged.
  double projection_gate_cos = 0.2;
  /// k of the kNN that defines the point weights w_i (mean squared kNN distance), >= 1. Default 8.
  int weight_neighbours = 8;
  /// Minimum number of support points; r is enlarged until reached, >= 6. Default 10.
  int min_support = 10;
  /// Eigenvalues below this fraction of the largest are dropped by the pseudo-inverse, in (0, 1). Default 1e-3.
  double eigen_cutoff_rel = 1e-3;
  /// Maximum bisection steps on log r, >= 1. Default 25.
  int max_bisection_steps = 25;
  /// Bisection stops when (r_hi − r_lo)/r_lo falls below this, > 0. Default 1e-2.
  double bisection_tolerance_rel = 1e-2;
  ErrorNormalisation normalisation = ErrorNormalisation::unit_diagonal;  ///< default unit_diagonal
  AuxPointMethod aux_method = AuxPointMethod::mls_height_fit;            ///< default mls_height_fit
  /// Seed of the pseudo-random visiting order (fixed for reproducibility). Default 20050101.
  std::uint32_t seed = 20050101u;

  /// \throws InvalidParameter naming the first field outside its range.
  void validate() const;
};

/// One sphere of the cover.
struct Sphere {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();     ///< c_j: a point of the cloud, mm
  Eigen::Vector3d aux_point = Eigen::Vector3d::Zero();  ///< x_j, mm (vertex of the output mesh)
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();    ///< unit outward surface normal at x_j
  double radius_mm = 0.0;                               ///< r_j
  bool fallback = false;       ///< x_j = c_j because the minimiser left the sphere
  bool radius_at_floor = false;  ///< E(r) > T_err already at the smallest admissible radius
  std::int64_t centre_index = -1;  ///< index of c_j in the cloud, -1 for a carrier-vertex seed
};

/// What spherical_cover() did.
struct CoverReport {
  std::size_t points = 0;          ///< input points
  std::size_t spheres = 0;         ///< spheres of the cover
  std::size_t fallbacks = 0;       ///< spheres whose auxiliary point fell back to the centre
  std::size_t mls_failures = 0;    ///< MLS fits rejected (ill-conditioned or outside), pseudo-inverse used
  std::size_t floor_bound = 0;     ///< spheres with radius_at_floor
  std::size_t at_r_max = 0;        ///< spheres capped at r_max
  double fallback_rate = 0.0;      ///< fallbacks / spheres
  double bbox_diagonal_mm = 0.0;   ///< L
  double r_min_mm = 0.0;           ///< floor used
  double r_max_mm = 0.0;           ///< cap used (r_max_rel · L)
  double radius_min_mm = 0.0, radius_p10_mm = 0.0, radius_median_mm = 0.0, radius_p90_mm = 0.0,
         radius_max_mm = 0.0, radius_mean_mm = 0.0;  ///< radius distribution
  double aux_offset_mean_mm = 0.0;  ///< mean ‖x_j − c_j‖
  std::size_t speculative_solves = 0;  ///< sphere solves done (includes discarded parallel ones)
  double seconds = 0.0;
};

struct CoverResult {
  std::vector<Sphere> spheres;
  CoverReport report;
};

/// Greedy adaptive spherical cover: visits the points in a seeded pseudo-random
/// order; each still uncovered point becomes a centre whose radius solves
/// E(r) = T_err by bracketing and bisection on log r (§8.5); the sphere covers
/// the points within α·r. Deterministic: the result does not depend on the
/// number of threads (candidate spheres are solved in parallel, accepted in order).
/// \pre cloud has unit normals.
/// \throws InvalidParameter for bad params, InvalidInput for an empty cloud or missing normals.
CoverResult spherical_cover(const PointCloud& cloud, const CoverParams& params = {});

/// Summarises radii/fallbacks of a set of spheres into a report (used by the CLI and tests).
CoverReport summarise_cover(const std::vector<Sphere>& spheres);

nlohmann::json to_json(const CoverReport& report);

}  // namespace ctmesh::surface
