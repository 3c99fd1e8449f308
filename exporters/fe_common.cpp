#include "exporters/fe_common.h"

#include <algorithm>
#include <cmath>

#include "core/errors.h"

namespace ctmesh::exporters::detail {

void check_tet_mesh(const TetMesh& mesh, const std::string& what) {
  if (mesh.tets.empty()) throw InvalidInput(what + ": the tetrahedral mesh is empty");
  const auto n = static_cast<int>(mesh.nodes.size());
  for (std::size_t i = 0; i < mesh.nodes.size(); ++i)
    if (!mesh.nodes[i].allFinite()) throw InvalidInput(what + ": node " + std::to_string(i) + " is not finite");
  auto check_index = [&](int v, std::size_t t) {
    if (v < 0 || v >= n) throw InvalidInput(what + ": tet " + std::to_string(t) + " has node index out of range");
  };
  for (std::size_t t = 0; t < mesh.tets.size(); ++t)
    for (int v : mesh.tets[t]) check_index(v, t);
  if (!mesh.tet_region.empty() && mesh.tet_region.size() != mesh.tets.size())
    throw InvalidInput(what + ": tet_region has the wrong size");
  for (int r : mesh.tet_region)
    if (r < 1) throw InvalidInput(what + ": region ids must be >= 1");
  if (!mesh.tet_mid_nodes.empty()) {
    if (mesh.tet_mid_nodes.size() != mesh.tets.size()) throw InvalidInput(what + ": tet_mid_nodes has the wrong size");
    for (std::size_t t = 0; t < mesh.tet_mid_nodes.size(); ++t)
      for (int v : mesh.tet_mid_nodes[t]) check_index(v, t);
  }
  if (mesh.boundary_face_tet.size() != mesh.boundary_faces.size())
    throw InvalidInput(what + ": boundary_face_tet has the wrong size");
  for (std::size_t f = 0; f < mesh.boundary_faces.size(); ++f) {
    const int t = mesh.boundary_face_tet[f];
    if (t < 0 || static_cast<std::size_t>(t) >= mesh.tets.size())
      throw InvalidInput(what + ": boundary face " + std::to_string(f) + " names no tet");
  }
}

int region_count(const TetMesh& mesh) {
  if (mesh.tet_region.empty()) return 1;
  return *std::max_element(mesh.tet_region.begin(), mesh.tet_region.end());
}

}  // namespace ctmesh::exporters::detail
