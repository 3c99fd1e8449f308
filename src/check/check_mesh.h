#pragma once
/// \file check_mesh.h
/// Full verification of a triangle mesh (ALGORITHMS §10, §12.2–12.3) and the quality gate of
/// `ctmesh check`. Works on the plain TriangleMesh, so any defective input can be checked.
///
/// Every check is counted and located (check/findings.h). check_mesh() never throws on a
/// defective mesh: defects are outcomes, not errors.

#include "check/findings.h"
#include "check/measures.h"
#include "check/self_intersections.h"
#include "check/topology.h"
#include "core/mesh.h"

#include <nlohmann/json_fwd.hpp>

#include <cstddef>
#include <string>
#include <vector>

namespace ctmesh::check {

/// Parameters of check_mesh().
struct CheckParams {
  bool self_intersections = true;        ///< run the AABB-tree self-intersection test (the slow part)
  double near_fold_deg = 0.1;            ///< near self-intersection: edge-adjacent fold below this angle, [0, 90]; TetGen's tolerance
  double near_contact_mm = 0.0;          ///< near contact: non-adjacent faces closer than the larger of this, ≥ 0 ...
  double near_contact_rel = 1e-6;        ///< ... and this × the bounding-box diagonal, [0, 0.01] (SelfIntersectionParams)
  double degenerate_radius_ratio = 1e-3; ///< a face is degenerate when ρ < this, [0, 1)
  double degenerate_area_mm2 = 1e-10;    ///< ... or when its area is below this (ALGORITHMS §10.8), ≥ 0
  double degenerate_min_angle_deg = 0.0; ///< ... or when its smallest angle is below this, [0, 30]; 0 (default): off
  /// A component (other than the largest by |volume|) is a tiny shell when its |signed volume| is
  /// below the larger of tiny_shell_volume_mm3 and tiny_shell_fraction × the largest |volume|.
  double tiny_shell_volume_mm3 = 1.0;    ///< absolute threshold, ≥ 0
  double tiny_shell_fraction = 1e-3;     ///< relative threshold, [0, 1)
  int radius_ratio_bins = 10;            ///< histogram bins of equal width over [0, 1], ≥ 1 (ALGORITHMS §14 uses 20)
  std::size_t max_examples = 10;         ///< located examples kept per finding
  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// Shape statistics over the measurable faces (valid indices, finite coordinates, not duplicate).
struct QualityStats {
  std::size_t faces = 0;                     ///< faces measured
  double radius_ratio_min = 0.0;             ///< ρ min (0 when no face)
  double radius_ratio_mean = 0.0;
  double radius_ratio_median = 0.0;
  double radius_ratio_p5 = 0.0;              ///< 5th percentile (nearest rank)
  double share_radius_ratio_ge_0_9 = 0.0;    ///< fraction of faces with ρ ≥ 0.9
  double share_radius_ratio_lt_0_3 = 0.0;    ///< fraction with ρ < 0.3
  std::vector<std::size_t> radius_ratio_histogram;  ///< CheckParams::radius_ratio_bins equal bins over [0, 1]
  int worst_face = -1;                       ///< face with the lowest ρ
  Eigen::Vector3d worst_face_position_mm = Eigen::Vector3d::Zero();  ///< its centroid
  double min_angle_deg = 0.0;                ///< smallest interior angle
  int min_angle_face = -1;
  Eigen::Vector3d min_angle_position_mm = Eigen::Vector3d::Zero();   ///< its centroid
  double edge_min_mm = 0.0, edge_mean_mm = 0.0, edge_max_mm = 0.0;  ///< over face sides (each side once per face)
  double area_min_mm2 = 0.0;                 ///< smallest face area
};

/// What check_mesh() found.
struct CheckReport {
  TopologyReport topology;           ///< combinatorial checks and per-component χ, genus, volume
  Finding non_finite_vertices;       ///< NaN or infinite coordinates
  Finding duplicate_vertices;        ///< same position as an earlier vertex (faces/vertices: the vertex and its first copy)
  Finding degenerate_faces;          ///< ρ < degenerate_radius_ratio or area < degenerate_area_mm2
  Finding inward_shells;             ///< closed oriented components whose sign of volume is wrong for their nesting
                                     ///< (outer shell with volume < 0, cavity with volume > 0)
  Finding tiny_shells;               ///< components below the tiny-shell volume
  std::vector<int> nesting_depth;    ///< per component: closed components around it (ray parity), −1 if not closed
  bool self_intersections_checked = false;
  SelfIntersectionReport self_intersections;
  QualityStats quality;
  double area_mm2 = 0.0;             ///< total surface area
  double volume_mm3 = 0.0;           ///< total signed volume (divergence theorem about the bbox centre)
  BoundingBox bbox;                  ///< of the finite vertices
  double seconds = 0.0;              ///< wall time of check_mesh()

  bool empty() const { return topology.face_count == 0; }
  bool closed() const { return topology.closed(); }
  bool manifold() const { return topology.manifold() && topology.duplicate_faces.count == 0; }
  bool oriented() const { return topology.oriented(); }
  bool outward() const { return inward_shells.count == 0; }
  bool finite() const { return non_finite_vertices.count == 0; }
  /// No intersecting pair (false when the test was not run).
  bool self_intersection_free() const { return self_intersections_checked && self_intersections.intersecting_pairs.count == 0; }
};

/// Runs every check. Linear except the self-intersection test (O(F log F) expected).
/// \throws InvalidParameter if `params` is out of range.
CheckReport check_mesh(const TriangleMesh& mesh, const CheckParams& params = {});

/// Gate profiles of `ctmesh check --profile`.
enum class Profile {
  kPrint,  ///< closed, manifold, consistently and outward oriented, no self-intersections,
           ///< no degenerate faces, no tiny shells, finite, valid indices
  kFem,    ///< print + radius-ratio minimum and 5th percentile, minimum angle, no near folds or near contacts (TetGen)
};

/// Thresholds of apply_gate(). Start from for_profile() and override fields.
struct GateParams {
  Profile profile = Profile::kPrint;
  bool require_closed = true;
  bool require_manifold = true;              ///< edges, vertices, and no duplicate faces
  bool require_oriented = true;              ///< consistent and outward
  bool require_no_self_intersections = true;
  bool require_no_near_folds = false;        ///< fem: TetGen rejects folds below 0.1°
  bool require_no_near_contacts = false;     ///< fem: no near contacts (non-adjacent faces nearly touching, vertex-adjacent folds)
  bool require_no_degenerate = true;
  bool require_no_tiny_shells = true;
  double min_radius_ratio = 0.0;             ///< fail when ρ min is below; 0 disables. fem default 0.1
  double min_radius_ratio_p5 = 0.0;          ///< fail when the 5th percentile of ρ is below; 0 disables. fem default 0.4
  double min_angle_deg = 0.0;                ///< fail when the smallest angle is below; 0 disables. fem default 5°
  /// Defaults of a profile (print: thresholds disabled; fem: 0.1, 0.4, 5°, near folds and near contacts on).
  static GateParams for_profile(Profile profile);
  /// \throws InvalidParameter naming the field when out of range.
  void validate() const;
};

/// One failed rule of the gate.
struct Violation {
  std::string rule;                 ///< e.g. "closed", "self_intersections", "min_radius_ratio"
  std::string message;              ///< one line: what and how many
  std::vector<Location> where;      ///< located examples
};

/// Outcome of the gate.
struct GateResult {
  bool passed = false;
  Profile profile = Profile::kPrint;
  std::vector<Violation> violations;  ///< in rule order; empty iff passed
};

/// Applies the gate to a report. An empty mesh always fails ("empty").
/// \throws InvalidParameter if `params` is out of range.
GateResult apply_gate(const CheckReport& report, const GateParams& params);

/// "print" / "fem"; parse_profile throws InvalidParameter on anything else.
std::string to_string(Profile profile);
Profile parse_profile(const std::string& name);

nlohmann::json to_json(const QualityStats& stats);
nlohmann::json to_json(const CheckReport& report);
nlohmann::json to_json(const GateResult& result);

/// Human-readable table of a report and (optionally) a gate result, for the CLI.
std::string format_report(const CheckReport& report, const GateResult* gate = nullptr);

}  // namespace ctmesh::check
