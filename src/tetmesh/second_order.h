#pragma once
/// \file second_order.h
/// Linear tets -> quadratic (C3D10) tets: one node per edge; mid-nodes of
/// boundary edges are moved onto the smooth surface through the edge's two
/// vertex normals (cubic Hermite midpoint, as in point-normal triangles,
/// Vlachos et al. 2001), except where that would make an element's Jacobian
/// non-positive.

#include <nlohmann/json_fwd.hpp>

#include "core/tet_mesh.h"

namespace ctmesh::tetmesh {

struct SecondOrderParams {
  /// Move boundary mid-edge nodes onto the smooth surface (default true); false = straight edges.
  bool curve_boundary = true;
  void validate() const {}
};

struct SecondOrderReport {
  std::size_t edges = 0;                ///< mid-edge nodes added
  std::size_t boundary_edges = 0;       ///< of them on the surface
  std::size_t curved = 0;               ///< boundary mid-nodes moved onto the smooth surface
  std::size_t kept_straight = 0;        ///< moved back because a Jacobian would be <= 0
  double max_offset_mm = 0;             ///< largest move of a mid-node off its straight edge
  double min_jacobian_ratio = 0;        ///< min over elements of det J(min sample) / det J(linear)
};

/// Adds tet_mid_nodes (order ab, bc, ca, ad, bd, cd) and the new nodes to `mesh`.
/// \pre mesh.boundary_faces describes the outward surface (as from tetrahedralize()).
SecondOrderReport make_second_order(TetMesh& mesh, const SecondOrderParams& params = {});

/// Smallest determinant of the C3D10 Jacobian of tet t over its 4 corners, 6 edge
/// midpoints and 4 Gauss points, divided by the determinant of the straight tet.
double quadratic_jacobian_ratio(const TetMesh& mesh, std::size_t t);

nlohmann::json to_json(const SecondOrderReport& report);

}  // namespace ctmesh::tetmesh
