#pragma once
/// \file optimize.h
/// Stage H, §9.5: topology-preserving optimisation of the dual mesh — edge flips,
/// tangential relaxation with re-projection onto a local fit of the cloud
/// (algebraic sphere or quadratic height field), curvature-adaptive edge splits up to a triangle budget, chord-sag offset.

#include "core/mesh.h"
#include "core/point_cloud.h"
#include "surface/spherical_cover.h"

#include <nlohmann/json_fwd.hpp>

namespace ctmesh::surface {

/// Parameters of optimize_surface().
struct OptimizeParams {
  /// Rounds of (flips + relaxation) before the splits, >= 0. Default 4 (ALGORITHMS.md §9.5 *measured*).
  int rounds_before_split = 4;
  /// Rounds of (flips + relaxation) after the splits, >= 0. Default 2.
  int rounds_after_split = 2;
  /// Tangential relaxation step toward the 1-ring centroid, in (0, 1]. Default 0.5.
  double relax_lambda = 0.5;
  /// Cloud points of the local fits used for re-projection, >= 6. Default 40.
  int projection_neighbours = 40;
  /// Re-project the vertices onto the algebraic sphere of their support (points and normals,
  /// pointcloud::fit_algebraic_sphere) instead of its quadratic height field. The height field
  /// still gives the curvature (split priority) and the chord sag. Default true. *Measured*
  /// (vertebra phantom at 1 mm slices, seeds 1 / 2 / 3 / 5, normal RMS): 5.23 / 5.19 / 5.34 /
  /// 5.18° → 4.80 / 4.72 / 4.77 / 4.73°; at 0.5 mm 3.27 → 3.20°; sphere and torus 0.02–0.05°
  /// better; distances the same or better. On the thin processes (radius 0.95 mm) the 40-point
  /// support wraps around the bone, where a height field is a poor model. With the sphere also
  /// for the chord sag the vertebra got worse (5.94°, volume +0.41 %): on a cylinder the
  /// sphere bends along the axis too.
  bool project_on_sphere = true;
  /// A vertex whose nearest cloud point is farther than this many mean point spacings has no
  /// data to follow: its re-projection is not applied, and in the relaxation it takes its
  /// 1-ring's centroid (a full Laplacian step), so that spikes and sheets that the cover or the
  /// relaxation left off the data are pulled back in. Not where the nearest point is a cap or
  /// rim sample (strided, sparse by design: on headsq's 3.2 mm pixels 52 vertices of the caps
  /// would count, and the volume moved by −0.13 %). >= 0, 0 = off. Default 3. *Measured*
  /// (LIDC2 at 120, d(S→MC)): max 6.7 → 2.8 mm, vertices farther than 2 mm 19 → 4 (a 6 mm
  /// finger of 4 vertices, and a spike from the cover 5.9 mm above the bone); the phantoms do
  /// not change (no vertex that far from its points).
  double off_data_spacings = 3.0;
  /// Edge flips only between faces whose normals differ by less than this, degrees, in (0, 180]. Default 10.
  double flip_max_dihedral_deg = 10.0;
  /// Triangle budget as a fraction of the carrier's triangle count, >= 0 (0: no splits). Default 0.6.
  double triangle_budget_rel = 0.6;
  /// Split passes (each followed by flips) sharing the budget, >= 1. Default 3.
  int split_passes = 3;
  /// Chord-sag compensation at the end: offsets each vertex along its fitted normal so that its
  /// star deviates from the local fit by zero on average (deviations measured at the edge
  /// midpoints, exact for a quadratic surface), instead of interpolating it from inside.
  /// Default true. *Measured* against grey-value MC (volume, `ctmesh run`): headsq −1.77 % →
  /// −1.08 %, TotalSegmentator −3.53 % → −2.48 %, LIDC2 −3.26 % → −0.81 %, with the former
  /// H·ē²/8 offset (isotropic estimate from the vertex's mean curvature) as the baseline.
  bool chord_sag_offset = true;
  /// Jacobi iterations of the chord-sag offset, >= 1. Default 2. *Measured* (volume vs MC on
  /// headsq / TotalSegmentator / LIDC2; vertebra phantom at 1 mm slices, normal RMS): 1: −1.22 /
  /// −2.66 / −1.38 %, 8.52°; 2: −1.08 / −2.48 / −0.81 %, 8.72°; 3: −1.01 / −2.40 / −0.59 %,
  /// 8.90° (H·ē²/8: 8.41°), and with 3 the mean distance to MC grows by 4–5 % on headsq and LIDC2.
  int sag_iterations = 2;
  /// Reject vertex moves that create new self-intersecting pairs (exact test after every
  /// relaxation, split pass and the sag offset). Default true.
  bool intersection_guard = true;
  /// The guard and the untangling also take the near self-intersections as pairs: faces folded
  /// onto each other below 0.1° and faces closer than 1e-6 of the bounding-box diagonal
  /// (check::SelfIntersectionParams' defaults, TetGen's tolerance; the FEM gate rejects them),
  /// which the repair otherwise removes and refills. Default true. *Measured* (genus against
  /// the carrier's, with the split rule of the guard): vtk_headsq 103 / 103 either way,
  /// TotalSegmentator 223 → 225 of 228 (the repair then has no pair left to cut out), LIDC2
  /// 941 → 944 of 953; reconstruction 5–15 % slower.
  bool untangle_near = true;
  /// Rounds of local Laplacian untangling of self-intersecting triangles at the end, >= 0.
  /// Default 100. *Measured* with a fixed number of rounds (pairs left, genus against the
  /// carrier's): headsq is clean after 12; TotalSegmentator 18 / 4 / 4 pairs after 30 / 70 / 300
  /// (genus 224 → 227 of 228); LIDC2 248 / 136 / 74 after 30 / 100 / 300 (genus 924 / 927 / 929
  /// of 953, optimisation 11.6 / 16.2 / 29.9 s).
  int untangle_rounds = 100;
  /// Untangling stops when this many rounds have not lowered the fewest pairs seen, >= 1.
  /// Default 30. A fixed point of the smoothing ends it early: TotalSegmentator's last 4 pairs
  /// from round 70 on (it stops at 98, genus 227). LIDC2's count rises and falls; it stops at
  /// round 49 with 214 pairs (genus 925, optimisation 14.6 s).
  int untangle_patience = 30;
  /// Before the untangling, the longest edge of every face with a radius ratio below this is
  /// flipped where the smaller ratio of the edge's two faces grows and both keep their
  /// orientation (caps: one angle near 180°, left by the sag offset and the relaxation near thin
  /// parts), in [0, 1). The untangling then tests the flipped faces too. 0 switches it off.
  /// Default 0.35, a margin over the minimum of 0.30. *Measured* (ρ min): vertebra
  /// phantom at 1 mm, seeds 1 / 3 / 6, none 0.344 / 0.358 / 0.315 in the pipeline (0.22 and
  /// 0.16 at seeds 2 and 6 of the surface bench); 0.3: 0.344 / 0.358 / 0.315 (bench 0.44, 0.38),
  /// realistic vertebra with a measured PSF 0.300; 0.35: 0.373 / 0.358 / 0.421, realistic 0.399.
  /// Distances and normals do not change.
  double cap_flip_radius_ratio = 0.35;

  /// \throws InvalidParameter naming the first field outside its range.
  void validate() const;
};

/// What optimize_surface() did.
struct OptimizeReport {
  std::size_t triangles_in = 0, triangles_out = 0;
  std::size_t triangle_budget = 0;  ///< triangle_budget_rel × carrier triangles
  std::size_t flips = 0, splits = 0;
  int rounds = 0;
  std::size_t projection_failures = 0;  ///< vertex fits that failed (vertex kept in place)
  double mean_projection_mm = 0.0;      ///< mean move of the last re-projection
  double mean_sag_offset_mm = 0.0;      ///< mean |chord-sag offset| over the vertices
  std::size_t self_intersections_found = 0;  ///< intersecting triangle pairs before untangling (near ones too with untangle_near)
  std::size_t self_intersections_left = 0;   ///< after untangling (0 is the target)
  int untangle_rounds = 0;                   ///< untangling rounds run
  std::size_t self_intersections_dual = 0;   ///< intersecting pairs of the input (dual) mesh (near ones too with untangle_near)
  std::size_t guard_tests = 0, guard_reverts = 0;  ///< intersection-guard tests and vertex reverts
  /// Of the guard's and the untangling's intersection tests, those run only around the faces
  /// changed since the last one (check::intersecting_pairs_near_local(); same pairs as a whole test).
  std::size_t local_intersection_tests = 0;
  double whole_test_seconds = 0.0;  ///< wall time of the whole intersection tests (index list included)
  double local_test_seconds = 0.0;  ///< wall time of the local ones (index-list update included)
  std::size_t sliver_flips = 0;              ///< flips of faces with radius ratio < 0.05 during untangling
  std::size_t cap_flips = 0;                 ///< flips of faces below cap_flip_radius_ratio before it
  std::size_t off_data_vertices = 0;         ///< vertices off the data (off_data_spacings) in the last relaxation
  double seconds = 0.0;
};

struct OptimizeResult {
  TriangleMesh mesh;
  OptimizeReport report;
};

/// Optimises a closed oriented 2-manifold triangle mesh against the cloud it came from.
/// Connectivity changes are flips and splits only, so topology is kept.
/// \pre mesh is a closed oriented manifold; cloud has normals.
/// \throws InvalidParameter for bad params; InvalidInput for a mesh OpenMesh cannot take
/// or a cloud without normals.
OptimizeResult optimize_surface(const TriangleMesh& mesh, const PointCloud& cloud, std::size_t carrier_triangles,
                                const OptimizeParams& params = {}, const CoverParams& cover = {});

nlohmann::json to_json(const OptimizeReport& report);

}  // namespace ctmesh::surface
