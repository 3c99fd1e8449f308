#pragma once
/// \file dual_mesh.h
/// Stage H: connectivity of the auxiliary points as the dual of a restricted
/// Voronoi partition of the marching-cubes carrier mesh (ALGORITHMS.md §9.2–9.4).

#include "core/mesh.h"
#include "core/point_cloud.h"
#include "surface/spherical_cover.h"

#include <nlohmann/json_fwd.hpp>

#include <vector>

namespace ctmesh::surface {

/// Parameters of dual_mesh().
struct ConnectivityParams {
  /// Candidate centres per carrier vertex for the labelling (kNN over centres), >= 1. Default 8.
  int label_neighbours = 8;
  /// Label by power distance ‖v − c‖² − r² instead of Euclidean distance. Default false.
  bool use_power_distance = false;
  /// Repair rounds that insert spheres at the cloud (§9.3) before clusters are turned into
  /// carrier-vertex seeds directly, >= 0. Default 50.
  int max_repair_rounds = 50;
  /// A violating cluster with fewer carrier vertices than this is turned into vertex seeds, >= 1. Default 4.
  int small_cluster_vertices = 4;
  /// Fold threshold of §9.4: a dual triangle with n_t·n_ref below this is folded, in [-1, 1]. Default 0.1.
  double fold_cos = 0.1;

  /// \throws InvalidParameter naming the first field outside its range.
  void validate() const;
};

/// What dual_mesh() did.
struct ConnectivityReport {
  std::size_t carrier_vertices = 0, carrier_triangles = 0;
  std::size_t spheres_in = 0;              ///< spheres of the cover
  std::size_t spheres_inserted = 0;        ///< added by the repair loop at cloud points
  std::size_t vertex_seeds = 0;            ///< added at carrier vertices (small clusters / late rounds)
  std::size_t spheres_removed = 0;         ///< spheres whose cluster ended empty (redundant)
  int repair_rounds = 0;                   ///< rounds with at least one violation
  std::size_t first_b1 = 0, first_b2 = 0, first_b3 = 0;  ///< violations found in the first check
  std::size_t final_violations = 0;        ///< B1+B2+B3 violations left (0 when valid)
  bool valid = false;                      ///< B1–B3 hold: the dual is homeomorphic to the carrier
  bool closed_oriented_manifold = false;   ///< direct check of the emitted mesh (§10.2)
  std::size_t vertices = 0, triangles = 0; ///< dual mesh size
  std::size_t folds_found = 0;             ///< dual triangles with n_t·n_ref < fold_cos
  std::size_t folds_left = 0;              ///< after moving the offending vertices to their centres
  double seconds = 0.0;
};

struct DualResult {
  TriangleMesh mesh;             ///< closed oriented 2-manifold when report.valid
  std::vector<Sphere> spheres;   ///< the spheres behind mesh.vertices (same order)
  ConnectivityReport report;
};

/// Labels each carrier vertex with its nearest normal-compatible centre, cleans the
/// clusters up, checks B1–B3 and inserts spheres until they hold, then emits one
/// triangle per three-label carrier face with the carrier's winding; vertices at x_j.
/// \pre carrier is a closed, oriented, edge-manifold triangle mesh in the cloud's frame.
/// \throws InvalidParameter for bad params; InvalidInput when the carrier is empty, has
/// out-of-range indices or an edge not shared by exactly two triangles, or the cloud lacks normals.
DualResult dual_mesh(const std::vector<Sphere>& spheres, const TriangleMesh& carrier, const PointCloud& cloud,
                     const CoverParams& cover = {}, const ConnectivityParams& params = {});

nlohmann::json to_json(const ConnectivityReport& report);

}  // namespace ctmesh::surface
