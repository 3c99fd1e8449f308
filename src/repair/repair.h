#pragma once
/// \file repair.h
/// Mesh repair (`ctmesh repair`, `ctmesh tetra --repair`): turns a defective triangle mesh
/// into one that passes the structural rules of the quality gate (check/check_mesh.h).
///
/// Every decision is taken from a check_mesh() report: each round runs the checks, applies the
/// first fix whose finding is present (in the order of the fields of RepairReport), and checks
/// again, until the gate passes or no fix applies. Fixes: drop invalid faces and faces on
/// non-finite vertices, merge vertices within a tolerance, drop duplicate faces, remove fins
/// (dangling faces on non-manifold edges; all faces of an edge that stays non-manifold), split
/// non-manifold vertices into one vertex per fan, split the edge at a T-junction, collapse
/// needles, flip or collapse caps, where a collapse would change the topology move a vertex
/// along the surface or split the cap's longest side instead (removing the face with its
/// vertices' stars only as the last resort), remove self-intersecting faces (pairs within one
/// component: folds) with a growing neighbourhood, fill holes (Liepa 2003: minimum-weight
/// triangulation by dihedral angle then area, centroid refinement with Delaunay edge flips,
/// membrane fairing of the new vertices; the two rims of an annulus that the repair removed —
/// round a thin handle — are joined by one tube instead, so that the genus stays), orient
/// components consistently (fewest flips) and outward, and remove tiny components.
///
/// Not done: intersections between two components (overlapping shells need a boolean union)
/// are reported in shell_intersections_left and left alone.
///
/// Guarantees: a mesh that already passes the gate is returned bit-for-bit unchanged; otherwise
/// unreferenced vertices are dropped as well. Repairing the output again changes nothing.

#include "check/check_mesh.h"
#include "core/mesh.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <string>
#include <vector>

namespace ctmesh::repair {

/// Parameters of repair_mesh(). Units are part of every field's name.
struct RepairParams {
  /// Vertices closer than this (mm) are merged into the lowest index, which keeps its position
  /// (single linkage over a grid); 0 merges exact duplicates only. ≥ 0. Default 1e-4 mm.
  double merge_tolerance_mm = 1e-4;
  /// Holes of the input whose perimeter is at most this (mm) are filled; larger ones are left
  /// and reported. Holes opened by the repair itself are always filled. ≥ 0; 0 fills no input hole.
  double max_hole_perimeter_mm = 100.0;
  /// Components other than the largest whose |signed volume| is below this (mm³), or below
  /// min_component_fraction × the largest, are removed: the check's tiny-shell rule with this
  /// absolute threshold (it replaces check.tiny_shell_volume_mm3). ≥ 0. Default 1 mm³.
  double min_component_volume_mm3 = 1.0;
  /// Relative threshold of the rule above, [0, 1). Default 1e-3 (the check's default).
  double min_component_fraction = 1e-3;
  /// Remove-and-refill rounds for self-intersections, each removing a neighbourhood one vertex
  /// ring larger than the last; when they run out with intersections left, the mesh is restored
  /// to its state before the first round (see RepairReport::self_intersections_unresolved).
  /// [0, 20]; 0 leaves self-intersections alone. Default 6.
  int max_self_intersection_rounds = 6;
  /// Vertex rings of faces removed around the intersecting faces in the first round, [0, 10]. Default 1.
  int neighbourhood_rings = 1;
  /// Also treat near self-intersections (near folds, near contacts; what TetGen rejects) like
  /// intersections. Default true.
  bool resolve_near_self_intersections = true;
  /// Gauss–Seidel sweeps of the umbrella (membrane) fairing of the vertices added in a hole, [0, 1000]. Default 100.
  int fairing_iterations = 100;
  /// Faces whose radius ratio 2·r_in/r_circ is below this are fixed like degenerate faces (needle
  /// collapse, cap flip or collapse): a shape clean-up for the fem gate's radius-ratio rule.
  /// [0, 0.5]; 0 (default) fixes only the check's degenerate faces (check.degenerate_radius_ratio).
  double min_radius_ratio = 0.0;
  /// Likewise for faces whose smallest angle is below this (degrees), [0, 30]; 0 (default): off.
  double min_angle_deg = 0.0;
  /// Once the mesh passes, faces whose radius ratio is below this get the local fixes that keep
  /// the topology — cap flip, collapse of a short side (link condition), vertex move along the
  /// surface — a few rounds, each undone where it makes an intersection; they are never cut out
  /// (unlike the faces below min_radius_ratio); counted with the degenerate faces' flips,
  /// collapses and moves. [0, 0.5]; 0 (default): off.
  double shape_radius_ratio = 0.0;
  /// The profile whose structural rules the repair aims at (its shape thresholds — radius
  /// ratio, minimum angle — are reported but not repaired). Default print.
  check::Profile profile = check::Profile::kPrint;
  /// Thresholds of the checks that decide (degenerate faces, near folds, ...). Its
  /// tiny_shell_volume_mm3, tiny_shell_fraction and max_examples are replaced by the fields above.
  check::CheckParams check;
  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// What repair_mesh() changed, one counter per operation.
struct RepairReport {
  /// The input already passed (and had no face below shape_radius_ratio): returned unchanged
  bool input_passed_gate = false;
  bool changed = false;                    ///< the output differs from the input
  std::size_t rounds = 0;                  ///< check-and-fix rounds run
  std::size_t invalid_faces_removed = 0;   ///< out-of-range or repeated indices, or a non-finite vertex
  std::size_t vertices_merged = 0;         ///< vertices merged into another within merge_tolerance_mm
  std::size_t duplicate_faces_removed = 0; ///< faces with the vertex set of an earlier face
  std::size_t fin_faces_removed = 0;       ///< faces removed on non-manifold edges
  std::size_t vertices_split = 0;          ///< vertices added by splitting non-manifold vertices (one per extra fan)
  std::size_t t_junctions_split = 0;       ///< edges split at a T-junction vertex
  std::size_t degenerate_edges_collapsed = 0;  ///< short edges of needles (and of small caps) collapsed
  std::size_t degenerate_edges_flipped = 0;    ///< longest edges of caps flipped
  /// Longest edges of caps split at a new vertex (where the flip would duplicate an edge and the
  /// collapse would change the topology: a handle narrowed to an edge's width)
  std::size_t degenerate_edges_split = 0;
  std::size_t degenerate_vertices_moved = 0;   ///< vertices of bad faces moved along the surface (no collapse kept the topology)
  std::size_t degenerate_faces_removed = 0;    ///< bad faces removed with their vertices' stars (hole refilled)
  /// Faces below min_radius_ratio or min_angle_deg left as they are (counted on the output): no
  /// flip, collapse or vertex move fixes them without changing the topology or making an
  /// intersection, and they are not degenerate by check.degenerate_*, so they are not cut out.
  std::size_t shape_faces_left = 0;
  std::size_t self_intersection_rounds = 0;    ///< remove-and-refill rounds run
  std::size_t self_intersecting_faces_removed = 0;  ///< faces removed by those rounds (with the neighbourhood)
  bool self_intersections_unresolved = false;  ///< rounds ran out; those removals were undone
  /// (Near) intersecting pairs between two components, left as they are: overlapping or touching
  /// shells need a boolean union, which this repair does not do.
  std::size_t shell_intersections_left = 0;
  std::size_t holes_filled = 0;            ///< boundary loops closed
  /// Of those, pairs closed by one tube: the two rims of an annulus that a removal opened
  /// (round a thin handle), which two discs would have cut
  std::size_t tubes_filled = 0;
  /// Of those tubes, the ones that joined a further rim of a removal that was a sphere with three
  /// or more holes (a pair of pants round a branching of thin bone) to the tube of its first two
  /// rims, so that the patch is closed as one branched surface, not as a tube and discs
  std::size_t branches_joined = 0;
  /// The first run kept handles (the rings of a removal stopped short of a whole handle, or a
  /// branched patch was closed as one) and then either did not end on a mesh that passes the
  /// gate or needed the self-intersection rounds past those rules and lost handles all the same
  /// (Σ (2 − χ − holes) / 2 below the input's); the repair ran again from the input without them
  /// and its result, which passes the gate and keeps as many handles as the first's (or both
  /// fail the gate), is the output. The counters are the second run's, `rounds` is both runs'
  bool handle_rules_dropped = false;
  std::size_t hole_faces_added = 0;        ///< triangles added in them
  std::size_t hole_vertices_added = 0;     ///< vertices added in them by refinement
  std::size_t holes_left = 0;              ///< input holes above max_hole_perimeter_mm (or not fillable)
  double largest_hole_left_mm = 0.0;       ///< perimeter of the largest of those
  std::size_t faces_flipped = 0;           ///< faces reversed to make components consistent
  std::size_t shells_flipped = 0;          ///< components reversed to point outward
  std::size_t components_removed = 0;      ///< tiny components removed
  std::size_t component_faces_removed = 0; ///< their faces
  std::size_t unreferenced_vertices_removed = 0;  ///< vertices no face uses, dropped at the end
  std::size_t input_vertices = 0, input_faces = 0, output_vertices = 0, output_faces = 0;
  check::GateResult input_gate;            ///< the gate (RepairParams::profile) on the input
  check::GateResult output_gate;           ///< ... and on the output
  double seconds = 0.0;                    ///< wall time
  double check_seconds = 0.0;              ///< of which the full checks of the rounds (check_mesh(), intersections included)
  double quick_check_seconds = 0.0;        ///< ... and the checks without intersections that start most rounds
  double final_check_seconds = 0.0;        ///< ... and the checks of the input and the output outside the rounds
};

/// Output of repair_mesh().
struct RepairResult {
  TriangleMesh mesh;          ///< the repaired mesh (the input itself when nothing was changed)
  RepairReport report;        ///< what changed
  check::CheckReport check;   ///< check_mesh() of the output
};

/// Repairs `mesh` (see the file comment). Never throws on a defective mesh.
/// \throws InvalidParameter if a field of `params` is out of range.
RepairResult repair_mesh(const TriangleMesh& mesh, const RepairParams& params = {});

nlohmann::json to_json(const RepairReport& report);

/// Human-readable table of the non-zero counters, for the CLI.
std::string format_report(const RepairReport& report);

}  // namespace ctmesh::repair
