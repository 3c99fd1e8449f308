#pragma once
/// \file topology.h
/// Combinatorial checks of a plain TriangleMesh (ALGORITHMS §10 items 1–6): index validity,
/// duplicate faces, closedness (boundary edges and holes), edge- and vertex-manifoldness,
/// orientation consistency, and per-component V, E, F, Euler characteristic, genus and
/// signed volume. Linear time (vertex–face incidence lists), parallel with TBB.

#include "check/findings.h"
#include "check/measures.h"
#include "core/mesh.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <utility>
#include <vector>

namespace ctmesh::check {

/// One closed loop of boundary edges (a hole, or the rim of an open sheet).
struct Hole {
  int edges = 0;                 ///< number of boundary edges in the loop
  double perimeter_mm = 0.0;     ///< sum of their lengths
  int first_vertex = -1;         ///< a vertex on the loop
  Eigen::Vector3d position_mm = Eigen::Vector3d::Zero();  ///< that vertex's position
  std::vector<int> vertices;     ///< the loop's vertices in the direction of their faces' half-edges
                                 ///< (a filling patch runs the other way); not in to_json()
};

/// Per connected component (faces connected through shared edges).
struct ComponentInfo {
  int faces = 0;                 ///< F (duplicate faces excluded)
  int edges = 0;                 ///< E, distinct undirected edges
  int vertices = 0;              ///< V, distinct referenced vertices
  int euler_characteristic = 0;  ///< χ = V − E + F
  std::optional<int> genus;      ///< (2 − χ)/2 when the component is closed, manifold and oriented (χ even)
  double signed_volume_mm3 = 0.0;  ///< divergence theorem about the mesh's bbox centre
  double area_mm2 = 0.0;         ///< surface area
  int boundary_edges = 0;        ///< edges with one face
  int non_manifold_edges = 0;    ///< edges with three or more faces
  int inconsistent_edges = 0;    ///< two-face edges whose faces disagree on orientation
  int non_manifold_vertices = 0; ///< vertices of this component with more than one fan
  int first_face = -1;           ///< lowest face index of the component
  bool closed() const { return boundary_edges == 0; }
  bool manifold() const { return non_manifold_edges == 0 && non_manifold_vertices == 0; }
  bool oriented() const { return inconsistent_edges == 0; }
};

/// What topology() found. Examples are in index order; at most TopologyParams::max_examples each.
struct TopologyReport {
  std::size_t vertex_count = 0;  ///< size of the vertex array
  std::size_t face_count = 0;    ///< size of the triangle array
  std::size_t edge_count = 0;    ///< distinct undirected edges of the valid, non-duplicate faces

  Finding out_of_range_faces;    ///< faces with a vertex index outside [0, V)
  Finding repeated_index_faces;  ///< faces that repeat a vertex index, e.g. (3, 3, 7)
  Finding duplicate_faces;       ///< faces with the same vertex set as an earlier face (any winding);
                                 ///< they are left out of all edge-based checks below
  Finding unreferenced_vertices; ///< vertices used by no valid face
  Finding boundary_edges;        ///< edges with exactly one face (vertices = ends, position = midpoint)
  Finding non_manifold_edges;    ///< edges with three or more faces
  Finding inconsistent_edges;    ///< two-face edges traversed in the same direction by both faces
  Finding non_manifold_vertices; ///< vertices whose faces form more than one edge-connected fan
  std::vector<Hole> holes;       ///< boundary loops, in order of their first boundary edge
  Finding t_junctions;           ///< boundary vertices lying exactly inside a boundary edge of their own
                                 ///< loop (a crack left by a split edge); vertices = (vertex, edge start),
                                 ///< faces = the face of that edge. Loops above 2000 edges are not searched.

  Components components;               ///< face → component (duplicates share their original's);
                                       ///< invalid faces form singleton components
  std::vector<ComponentInfo> component_info;  ///< indexed by component
  int euler_characteristic = 0;        ///< χ of the whole mesh (valid, non-duplicate faces)

  /// Every edge has exactly two faces (and every face is valid).
  bool closed() const { return boundary_edges.count == 0 && out_of_range_faces.count == 0 && repeated_index_faces.count == 0; }
  /// No edge with three or more faces, no vertex with more than one fan.
  bool manifold() const { return non_manifold_edges.count == 0 && non_manifold_vertices.count == 0; }
  /// Neighbouring faces agree on orientation across every two-face edge.
  bool oriented() const { return inconsistent_edges.count == 0; }
};

/// Parameters of topology().
struct TopologyParams {
  std::size_t max_examples = 10;  ///< located examples kept per finding, ≥ 0
  /// \throws InvalidParameter never at present (kept for the house style).
  void validate() const {}
};

/// Runs the combinatorial checks. Never throws on defective input (that is what it reports).
TopologyReport topology(const TriangleMesh& mesh, const TopologyParams& params = {});

/// Genus summed over the components that have one (closed, manifold, oriented); `without`, if
/// given, receives how many components have none.
int genus_sum(const TopologyReport& report, int* without = nullptr);

namespace detail {
/// topology() that also returns which faces took part in the edge analysis (valid, not duplicate).
TopologyReport topology(const TriangleMesh& mesh, const TopologyParams& params, std::vector<std::uint8_t>* kept);
/// The fans around a vertex: `spokes` holds (other vertex, local face index in [0, k)) for each
/// edge end of the vertex's k faces; faces that share an other vertex are one fan. Sorts
/// `spokes`, uses `parent` as scratch; returns the number of fans (> 1: a non-manifold vertex).
int count_fans(std::vector<std::pair<int, int>>& spokes, int k, std::vector<int>& parent);
/// A boundary edge as a half-edge in its face's direction.
struct BoundaryHalfEdge {
  int from, to, face;
};
/// Chains boundary half-edges into loops, appended to `holes`, and adds to `t_junctions` (at most
/// `max_examples` examples) each loop vertex lying exactly inside another edge of its loop
/// (loops of up to 2000 edges). The one implementation for topology() and repair's local check.
void chain_boundary_loops(const std::vector<BoundaryHalfEdge>& rim, const std::vector<Eigen::Vector3d>& positions,
                          std::size_t max_examples, std::vector<Hole>& holes, Finding& t_junctions);
}  // namespace detail

nlohmann::json to_json(const Hole& hole);
nlohmann::json to_json(const ComponentInfo& component);
nlohmann::json to_json(const TopologyReport& report);

}  // namespace ctmesh::check
