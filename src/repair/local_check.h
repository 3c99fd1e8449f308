#pragma once
/// \file local_check.h
/// Internal to ctmesh::repair: the check that starts most repair rounds (check_mesh() without
/// the self-intersection test), kept up to date at a cost in proportion to what the last round
/// changed instead of re-run over the whole mesh.
///
/// It fills the findings that the fixers before the self-intersection step read, and that the
/// gate's rules other than the shells' read, exactly as check_mesh() would (same counts, same
/// examples in the same order): repeated-index faces, boundary edges with the holes and
/// T-junctions, non-manifold edges, inconsistent edges, non-manifold vertices, degenerate faces.
/// Not filled: components and their shells (inward and tiny shells), quality statistics,
/// bounding box, duplicate vertices. The repair reads those only from its full checks.
///
/// What a round changed is found from the mesh itself: the faces are aligned with the last
/// ones through the compactions that faces_removed() was told of (faces are changed in place,
/// removed keeping their order, or appended), a face whose indices differ is new, and a vertex
/// whose coordinates differ (bit for bit) has moved. Only the faces and edges at the vertices of
/// new, changed and removed faces, and the faces of moved vertices, are tested again; the rest
/// is carried over. Linear passes over the arrays remain (alignment, the incidence of the dirty
/// vertices), but no sort and no per-face geometry of the whole mesh.

#include "check/check_mesh.h"
#include "core/mesh.h"

#include <cstdint>
#include <map>
#include <optional>
#include <utility>
#include <vector>

namespace ctmesh::repair::detail {

class LocalCheck {
 public:
  /// `params`: the degenerate-face thresholds (degenerate_radius_ratio, degenerate_area_mm2,
  /// degenerate_min_angle_deg) of the check it stands for.
  explicit LocalCheck(const check::CheckParams& params) : params_(params) {}

  /// The report for `mesh` (see the file comment for what it holds), or nullopt when the mesh
  /// has what this check does not follow: an out-of-range index, a duplicate face or a
  /// non-finite vertex. The caller then runs check_mesh(); the next call starts afresh.
  std::optional<check::CheckReport> update(const TriangleMesh& mesh);

  /// The faces with dead[f] set were removed from the mesh, keeping the order of the others
  /// (dead is indexed by the faces as they were before the removal).
  void faces_removed(const std::vector<std::uint8_t>& dead);

  /// The mesh was replaced otherwise (e.g. restored from a copy): the next update() starts afresh.
  void reset() { valid_ = false; }

  /// Faces tested again by the last update() (all of them when it started afresh).
  std::size_t last_faces_retested() const { return retested_; }

 private:
  struct EdgeRecord {
    int kind = 0;     // 1 boundary, 2 non-manifold, 3 inconsistent
    int f0 = -1, f1 = -1;  // the two lowest faces of the edge (f1 = -1 for a boundary edge)
    int forward = 0;  // boundary edge: 1 when its face has a -> b
  };
  check::CheckParams params_;
  bool valid_ = false;
  std::vector<std::array<int, 3>> faces_;   // the faces at the last update()
  std::vector<Eigen::Vector3d> vertices_;   // the vertices at the last update()
  std::vector<int> new_index_;              // face at the last update() -> its index now (-1: removed)
  std::vector<std::uint8_t> repeated_;      // per face: repeated index
  std::vector<std::uint8_t> degenerate_;    // per face: degenerate by params_
  std::vector<int> non_manifold_vertex_;   // per vertex: its lowest valid face if it is non-manifold, else -1
  std::map<std::pair<int, int>, EdgeRecord> edges_;  // boundary, non-manifold and inconsistent edges
  std::size_t retested_ = 0;
};

/// The self-intersection findings of the repair's whole checks (check_mesh() with every example),
/// kept up to date from the last ones: the pairs of faces that did not change since (aligned
/// through the compactions, as LocalCheck's) are carried over, and the changed faces are tested
/// against the faces near them (check::detail::self_intersections_of_changed()). The same
/// findings as the whole test, in the same order; the statistics (candidate pairs, faces
/// tested) count the local test only.
class LocalIntersections {
 public:
  /// `params`: the intersection thresholds of the check (near folds, near contacts).
  explicit LocalIntersections(const check::CheckParams& params);

  /// Remembers `report`, the whole test of `mesh` by check_mesh() with every example.
  void store(const TriangleMesh& mesh, const check::SelfIntersectionReport& report);

  /// The whole test's findings for `mesh`, or nullopt when nothing is stored, more than a
  /// quarter of the faces changed, or the near-contact distance (relative to the bounding box)
  /// changed; then the caller runs the whole test and store()s it.
  std::optional<check::SelfIntersectionReport> update(const TriangleMesh& mesh);

  /// As LocalCheck::faces_removed().
  void faces_removed(const std::vector<std::uint8_t>& dead);
  void reset() { valid_ = false; }

 private:
  check::SelfIntersectionParams params_;
  bool valid_ = false;
  std::vector<std::array<int, 3>> faces_;
  std::vector<Eigen::Vector3d> vertices_;
  std::vector<int> new_index_;
  check::SelfIntersectionReport report_;
};

}  // namespace ctmesh::repair::detail
