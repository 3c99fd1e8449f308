#pragma once
// Internal helpers of the finite-element writers (INP, VTU, MSH).

#include <string>

#include "core/tet_mesh.h"

namespace ctmesh::exporters::detail {

/// Throws InvalidInput naming `what` when the mesh is empty, an index is out of
/// range, a coordinate is not finite, or the per-tet arrays have the wrong size.
void check_tet_mesh(const TetMesh& mesh, const std::string& what);

/// Number of regions = largest tet_region (1 when tet_region is empty).
int region_count(const TetMesh& mesh);

/// Region of tet t (1 when tet_region is empty).
inline int region_of(const TetMesh& mesh, std::size_t t) {
  return mesh.tet_region.empty() ? 1 : mesh.tet_region[t];
}

}  // namespace ctmesh::exporters::detail
