#pragma once
/// \file hole_filling.h
/// Internal to ctmesh::repair: fills one boundary loop after Liepa 2003, "Filling holes in
/// meshes" (SGP): a minimum-weight triangulation of the loop (weight = largest dihedral angle,
/// then area; O(n³), so loops above FillParams::max_dp_vertices get a centroid fan instead),
/// then refinement by centroid splits where the triangles are larger than the density of the
/// surrounding mesh, with Delaunay edge flips, then umbrella (membrane) fairing of the new vertices.

#include "core/mesh.h"

#include <Eigen/Core>

#include <array>
#include <functional>
#include <vector>

namespace ctmesh::repair::detail {

struct FillParams {
  double min_radius_ratio = 1e-3;  ///< triangles below this are a last resort in the triangulation
  double min_angle_deg = 0.0;      ///< ... and those with a smaller angle than this (0: no angle rule)
  int fairing_iterations = 100;    ///< Gauss–Seidel sweeps over the new vertices
  int max_dp_vertices = 400;       ///< loops above this get a centroid fan instead of the O(n³) triangulation
  double density_factor = 1.41421356237;  ///< Liepa's α: split when α·|centroid − vertex| exceeds the local edge length
};

/// The triangles and new vertices closing one loop. Face indices ≥ mesh.vertices.size() refer
/// to new_vertices (index − mesh.vertices.size()).
struct HolePatch {
  std::vector<std::array<int, 3>> faces;
  std::vector<Eigen::Vector3d> new_vertices;
};

/// Fills the loop `loop` (vertex indices in the direction of their faces' half-edges, so the
/// patch runs the other way). `outer_apex[i]` is the third vertex of the mesh face on the edge
/// loop[i] → loop[i + 1] (−1 if none), `edge_length_mm[i]` the mean edge length of the mesh around
/// loop[i]. `has_edge(a, b)` tells whether the mesh already has the edge {a, b} (so that the patch
/// never duplicates one). Returns false when the loop cannot be closed without duplicating an edge.
bool fill_hole(const TriangleMesh& mesh, const std::vector<int>& loop, const std::vector<int>& outer_apex,
               const std::vector<double>& edge_length_mm, const std::function<bool(int, int)>& has_edge,
               const FillParams& params, HolePatch& out);

/// Closes two loops that were the two rims of one annulus by a tube (a strip of triangles
/// between them, then the same refinement and fairing), so that the genus stays what it was;
/// filling each by a disc would cut a handle (or split a component). Each loop is given like
/// fill_hole()'s, with its outer apexes and edge lengths. The strip is a dynamic-programming choice over the
/// rungs (new edges between the loops) minimising, per face, the angle to the mesh face it
/// continues plus 1 − radius ratio. Returns false when the loops share a vertex or every strip
/// would duplicate an edge.
bool fill_tube(const TriangleMesh& mesh, const std::vector<int>& loop_a, const std::vector<int>& loop_b,
               const std::vector<int>& outer_apex_a, const std::vector<int>& outer_apex_b,
               const std::vector<double>& edge_length_a_mm, const std::vector<double>& edge_length_b_mm,
               const std::function<bool(int, int)>& has_edge, const FillParams& params, HolePatch& out);

}  // namespace ctmesh::repair::detail
