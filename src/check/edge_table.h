#pragma once
/// \file edge_table.h
/// Internal to ctmesh::check: the undirected edges of a TriangleMesh with their incident
/// faces, built in linear time from vertex–face incidence lists (no global sort, no hash
/// map), parallel over vertices. Shared by measures.cpp, topology.cpp and check_mesh.cpp.

#include "core/mesh.h"

#include <cstdint>
#include <vector>

namespace ctmesh::check::detail {

/// One undirected edge {a, b}, a < b.
struct Edge {
  int a = 0;
  int b = 0;
  int begin = 0;    ///< first entry in EdgeTable::edge_faces
  int count = 0;    ///< number of incident faces
  int forward = 0;  ///< how many of them contain the directed edge a → b
};

/// Edge and incidence structure over the faces selected by `use_face`.
struct EdgeTable {
  std::vector<int> vf_offset;        ///< CSR offsets, size vertices + 1
  std::vector<int> vf_faces;         ///< faces incident to each vertex, in increasing order
  std::vector<Edge> edges;           ///< sorted by (a, b)
  std::vector<int> edge_faces;       ///< incident faces of each edge, increasing
  std::vector<std::uint8_t> edge_forward;  ///< parallel to edge_faces: 1 when the face has a → b
  std::vector<int> vertex_edge_offset;     ///< edges with a == v are [offset[v], offset[v+1])
};

/// True when all three indices are in [0, vertex_count) and pairwise distinct.
bool face_is_valid(const std::array<int, 3>& t, std::size_t vertex_count);

/// Vertex → incident faces (CSR) over faces with use_face[f] != 0, faces in increasing order.
void build_vertex_faces(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face,
                        std::vector<int>& offset, std::vector<int>& faces);

/// Builds the table over faces f with use_face[f] != 0 (which must be valid faces).
EdgeTable build_edge_table(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face);

/// Union–find with path halving; components numbered by their lowest element.
class UnionFind {
 public:
  explicit UnionFind(int n);
  int find(int x);
  void unite(int x, int y);
  /// Labels in [0, count) ordered by lowest element; returns count.
  int labels(std::vector<int>& out);

 private:
  std::vector<int> parent_;
};

}  // namespace ctmesh::check::detail
