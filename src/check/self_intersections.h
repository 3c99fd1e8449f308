#pragma once
/// \file self_intersections.h
/// Self-intersection test of a triangle mesh (ALGORITHMS §10.7): an AABB tree over the
/// triangles, then exact triangle–triangle predicates (check/predicates.h) on every pair of
/// overlapping boxes. Pairs that share an edge intersect only when they fold onto each other
/// (coplanar, third vertices on the same side); pairs that share one vertex intersect when an
/// opposite edge of one meets the other (this covers the coplanar overlap case too); vertices
/// at identical positions count as shared. Also finds near folds: edge-adjacent pairs whose
/// dihedral opening angle is below a tolerance (TetGen rejects those at 0.1°), and near contacts:
/// non-adjacent pairs closer than a distance tolerance, or vertex-adjacent pairs folded onto each other.

#include "check/findings.h"
#include "core/mesh.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <array>
#include <cstdint>
#include <vector>

namespace ctmesh::check {

/// Parameters of find_self_intersections().
struct SelfIntersectionParams {
  /// Edge-adjacent faces whose opening angle (0° = folded flat onto each other, 180° = flat
  /// continuation) is in (0, near_fold_deg) are reported as near self-intersections. TetGen's
  /// tolerance is 0.1°. In [0, 90]; 0 disables the near-fold check.
  double near_fold_deg = 0.1;
  /// Near contacts: faces that share no vertex and do not intersect but come closer than the
  /// larger of near_contact_mm and near_contact_rel × the bounding-box diagonal (TetGen's
  /// coplanarity tolerance is relative, 1e-8 by default; the default here is a wider margin).
  /// Pairs sharing one vertex are near contacts when their planes are within near_fold_deg and
  /// they overlap (their wedges at the shared vertex intersect: one folded onto the other).
  double near_contact_mm = 0.0;   ///< absolute distance, ≥ 0
  double near_contact_rel = 1e-6; ///< relative to the bounding-box diagonal, [0, 0.01]; both 0 disables
  std::size_t max_examples = 10;  ///< located examples kept per finding
  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// What find_self_intersections() found.
struct SelfIntersectionReport {
  Finding intersecting_pairs;  ///< face pairs (faces[0] < faces[1]) with a common point that is
                               ///< not a shared vertex or edge; position = a point of the intersection
  Finding near_folds;          ///< edge-adjacent pairs folded to less than near_fold_deg (not intersecting)
  Finding near_contacts;       ///< non-intersecting pairs closer than the near-contact distance (no shared
                               ///< vertex), or sharing one vertex, nearly coplanar and overlapping;
                               ///< position = the midpoint of the closest points / the shared vertex
  double near_contact_distance_mm = 0.0;  ///< the distance tolerance that was applied
  std::size_t faces_involved = 0;     ///< distinct faces in intersecting pairs
  std::size_t candidate_pairs = 0;    ///< box-overlapping pairs given to the exact test
  std::size_t faces_tested = 0;       ///< faces in the tree (valid, finite, non-degenerate, not duplicate)
  double seconds = 0.0;               ///< wall time
};

/// Runs the test on all faces that have valid indices, finite coordinates, non-collinear
/// vertices and are not duplicates of an earlier face (those are reported by other checks).
SelfIntersectionReport find_self_intersections(const TriangleMesh& mesh, const SelfIntersectionParams& params = {});

/// The intersecting pairs (faces[0] < faces[1], in increasing order) that involve a face with
/// changed[f] != 0: what a re-test needs after only those faces moved (the pairs of the other
/// faces are those of the last test). The changed faces are tested against every face whose
/// box overlaps theirs, with the exact predicates of find_self_intersections(), so the result
/// is the same as filtering a whole test. Used by the optimisation's guard and untangling.
/// \throws InvalidInput when changed.size() differs from the face count.
std::vector<std::array<int, 2>> intersecting_pairs_near(const TriangleMesh& mesh, const std::vector<std::uint8_t>& changed);

/// The same with the near self-intersections of `params` too: near folds and near contacts,
/// the contact distance taken against the bounding box of all tested faces as in a whole test
/// (max_examples is ignored). Used by the repair to undo a local fix that made one.
/// \throws InvalidInput as above; InvalidParameter for bad params.
std::vector<std::array<int, 2>> intersecting_pairs_near(const TriangleMesh& mesh, const std::vector<std::uint8_t>& changed,
                                                        const SelfIntersectionParams& params);

/// The same pairs as intersecting_pairs_near(mesh, changed, params), at a cost that grows with
/// the changed faces and the faces near them rather than with the mesh: no tree over all faces
/// and no sort of all faces or vertices (a few linear passes over the arrays remain). The
/// faces near the changed ones are found with boxes a little larger than the test's (any face
/// more only adds pairs that the filter drops), duplicates among them by their vertex sets (a
/// duplicate has the same box), and shared vertices by position among them. For a few changed
/// faces in a large mesh: the repair's test of each round's local fixes.
/// \throws InvalidInput when changed.size() differs from the face count; InvalidParameter for bad params.
std::vector<std::array<int, 2>> intersecting_pairs_near_local(const TriangleMesh& mesh,
                                                              const std::vector<std::uint8_t>& changed,
                                                              const SelfIntersectionParams& params);

namespace detail {
/// Which faces a self-intersection test takes: those of find_self_intersections() (valid,
/// finite, not collinear, not a duplicate of an earlier such face) or those of check_mesh()
/// (valid, finite, not a duplicate of an earlier valid face, no two vertices at one position,
/// not collinear with radius ratio 0).
enum class FaceRule { kTestable, kCheckMesh };

/// What a whole test on the faces of `rule` finds, as find_self_intersections() reports it
/// (examples in order, up to params.max_examples), restricted to the pairs with a face
/// with changed[f] != 0, at the cost of intersecting_pairs_near_local(); near_contact_distance_mm
/// is the whole test's. candidate_pairs and faces_tested count the local test only. With the
/// pairs of a whole test that involve no changed face (those faces are as they were), this is
/// the whole test of the mesh after a local change.
/// \throws InvalidInput when changed.size() differs from the face count; InvalidParameter for bad params.
SelfIntersectionReport self_intersections_of_changed(const TriangleMesh& mesh, const std::vector<std::uint8_t>& changed,
                                                     const SelfIntersectionParams& params, FaceRule rule);

/// find_self_intersections() on the faces with use_face[f] != 0 (which must satisfy the conditions above).
/// `canonical[v]` maps each vertex to the first vertex at the same position.
SelfIntersectionReport find_self_intersections(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face,
                                               const std::vector<int>& canonical,
                                               const SelfIntersectionParams& params);
/// canonical[v] = lowest vertex index at exactly the same position as v (non-finite: itself).
std::vector<int> canonical_vertices(const TriangleMesh& mesh);
/// The near-contact distance of a test on the faces with use_face[f] != 0: the larger of
/// near_contact_mm and near_contact_rel × the diagonal of their bounding box.
double contact_distance_mm(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face,
                           const SelfIntersectionParams& params);
}  // namespace detail

nlohmann::json to_json(const SelfIntersectionReport& report);

}  // namespace ctmesh::check
