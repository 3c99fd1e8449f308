#pragma once
/// \file reconstruct_surface.h
/// Stages G + H in one call: filtered oriented points + marching-cubes carrier →
/// closed, oriented, optimised triangle mesh (ALGORITHMS.md §8–9).

#include "core/mesh.h"
#include "core/point_cloud.h"
#include "surface/dual_mesh.h"
#include "surface/optimize.h"
#include "surface/spherical_cover.h"

#include <nlohmann/json_fwd.hpp>

namespace ctmesh::surface {

/// Parameters of reconstruct_surface().
struct SurfaceParams {
  CoverParams cover;                ///< stage G
  ConnectivityParams connectivity;  ///< stage H, §9.2–9.4
  OptimizeParams optimize;          ///< stage H, §9.5
  bool use_optimize = true;         ///< run §9.5 (default true; *measured*: it is not optional)

  /// \throws InvalidParameter naming the first bad field of any sub-struct.
  void validate() const;
};

/// Per-sub-stage reports and the total time.
struct SurfaceReport {
  CoverReport cover;
  ConnectivityReport connectivity;
  OptimizeReport optimize;
  bool optimized = false;     ///< false when skipped (use_optimize or an invalid dual)
  std::size_t vertices = 0, triangles = 0;
  double seconds = 0.0;
};

struct SurfaceResult {
  TriangleMesh mesh;  ///< grid frame, mm, counter-clockwise seen from outside
  SurfaceReport report;
};

/// Runs spherical_cover(), dual_mesh() and optimize_surface() sharing one kd-tree.
/// \pre filtered_points are in the grid frame with unit outward normals; carrier is the
/// closed, oriented marching-cubes mesh of the same segmentation in the same frame.
/// \throws InvalidParameter for bad params; InvalidInput for an empty cloud, missing normals
/// or a carrier that is not closed edge-manifold.
SurfaceResult reconstruct_surface(const PointCloud& filtered_points, const TriangleMesh& carrier,
                                  const SurfaceParams& params = {});

nlohmann::json to_json(const SurfaceReport& report);

}  // namespace ctmesh::surface
