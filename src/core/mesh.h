#pragma once
/// \file mesh.h
/// The two mesh representations of ctmesh and the conversions between them.
///
/// * TriangleMesh: plain indexed triangles (libigl V/F style). It can hold any
///   input, including defective, non-manifold ones, so readers, marching cubes,
///   checks, repair and exporters use it.
/// * HalfedgeMesh: the one OpenMesh type of the project (double precision).
///   Stages that need adjacency on a 2-manifold (surface optimisation,
///   smoothing, curvature) convert to it.
///
/// Orientation convention: triangles are counter-clockwise seen from outside,
/// i.e. (b - a) x (c - a) points out of the solid; the signed volume of every
/// outer shell is positive. Coordinates are millimetres.

#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace ctmesh {

struct Grid;

/// Indexed triangle mesh; vertex indices are 0-based.
struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;      ///< positions, mm
  std::vector<std::array<int, 3>> triangles;  ///< counter-clockwise seen from outside

  bool empty() const { return triangles.empty(); }
};

/// OpenMesh traits: double-precision points and normals, status flags for deletion.
struct MeshTraits : public OpenMesh::DefaultTraitsDouble {
  VertexAttributes(OpenMesh::Attributes::Status | OpenMesh::Attributes::Normal);
  FaceAttributes(OpenMesh::Attributes::Status | OpenMesh::Attributes::Normal);
  EdgeAttributes(OpenMesh::Attributes::Status);
  HalfedgeAttributes(OpenMesh::Attributes::Status | OpenMesh::Attributes::PrevHalfedge);
};

/// The project's one OpenMesh type.
using HalfedgeMesh = OpenMesh::TriMesh_ArrayKernelT<MeshTraits>;

/// Names of custom OpenMesh properties, collected here so that stages agree.
namespace property_names {
inline constexpr const char* vertex_mean_curvature = "v:mean_curvature";  ///< double, 1/mm
inline constexpr const char* vertex_quality = "v:quality";                ///< double, [0, 1]
inline constexpr const char* vertex_sphere_normal = "v:sphere_normal";    ///< Vec3d, unit
}  // namespace property_names

/// Builds a halfedge mesh. Throws InvalidInput if a triangle cannot be added
/// (non-manifold input, repeated vertex); run check/repair first for arbitrary input.
HalfedgeMesh to_halfedge(const TriangleMesh& mesh);

/// Copies vertices and faces out of a halfedge mesh (deleted elements are skipped).
TriangleMesh to_triangle_mesh(const HalfedgeMesh& mesh);

/// Maps a mesh from the grid frame of `grid` to the LPS patient frame; flips the
/// winding when the grid is mirrored so that triangles stay outward oriented.
TriangleMesh to_patient_frame(TriangleMesh mesh, const Grid& grid);

/// Inverse of to_patient_frame().
TriangleMesh to_grid_frame(TriangleMesh mesh, const Grid& grid);

}  // namespace ctmesh
