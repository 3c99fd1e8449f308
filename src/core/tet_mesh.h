#pragma once
/// \file tet_mesh.h
/// Linear tetrahedral mesh, the output of src/tetmesh and the input of the FE
/// exporters (INP, VTU, MSH). Plain data so that exporters need no TetGen.
///
/// Conventions: node coordinates in mm (LPS patient frame when made from an
/// exported surface); every tetrahedron (a, b, c, d) is positively oriented,
/// det[b - a, c - a, d - a] > 0, which is the C3D4 / VTK_TETRA / Gmsh order.
/// Boundary faces are counter-clockwise seen from outside the solid.

#include <Eigen/Core>

#include <array>
#include <vector>

namespace ctmesh {

struct TetMesh {
  std::vector<Eigen::Vector3d> nodes;           ///< mm
  std::vector<std::array<int, 4>> tets;         ///< 0-based node indices, positive volume
  std::vector<int> tet_region;                  ///< region id per tet (>= 1), one per closed shell
  std::vector<std::array<int, 3>> boundary_faces;  ///< outward oriented surface triangles
  std::vector<int> boundary_face_tet;           ///< the tet owning each boundary face
  /// Mid-edge nodes for second-order (C3D10) elements: 6 per tet in the order
  /// (ab, bc, ca, ad, bd, cd); empty for linear meshes.
  std::vector<std::array<int, 6>> tet_mid_nodes;
};

/// Signed volume (mm^3) of tetrahedron (a, b, c, d): det[b-a, c-a, d-a] / 6.
double tet_signed_volume(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                         const Eigen::Vector3d& d);

}  // namespace ctmesh
