// The gate only reads a CheckReport, so the CLI, the pipeline and tests apply the same rules.
#include "check/check_mesh.h"
#include "core/errors.h"

#include <cmath>
#include <sstream>

namespace ctmesh::check {

std::string to_string(Profile p) { return p == Profile::kFem ? "fem" : "print"; }

Profile parse_profile(const std::string& name) {
  if (name == "print") return Profile::kPrint;
  if (name == "fem") return Profile::kFem;
  throw InvalidParameter("GateParams::profile must be 'print' or 'fem', got '" + name + "'");
}

GateParams GateParams::for_profile(Profile profile) {
  GateParams g;
  g.profile = profile;
  if (profile == Profile::kFem) {
    g.min_radius_ratio = 0.1;
    g.min_radius_ratio_p5 = 0.4;
    g.min_angle_deg = 5.0;
    g.require_no_near_folds = true;
    g.require_no_near_contacts = true;
  }
  return g;
}

void GateParams::validate() const {
  auto check = [](const char* field, double v, double hi) {
    if (!(v >= 0 && v <= hi))
      throw InvalidParameter(std::string("GateParams::") + field + " must be in [0, " + std::to_string(hi) + "], got " +
                             std::to_string(v));
  };
  check("min_radius_ratio", min_radius_ratio, 1.0);
  check("min_radius_ratio_p5", min_radius_ratio_p5, 1.0);
  check("min_angle_deg", min_angle_deg, 60.0);
}

namespace {
std::string fmt(double v) {
  std::ostringstream s;
  s.precision(4);
  s << v;
  return s.str();
}
}  // namespace

GateResult apply_gate(const CheckReport& r, const GateParams& g) {
  g.validate();
  GateResult out;
  out.profile = g.profile;
  auto fail = [&out](const std::string& rule, const std::string& message, const std::vector<Location>& where = {}) {
    out.violations.push_back({rule, message, where});
  };
  auto count_rule = [&](const std::string& rule, const Finding& f, const std::string& what) {
    if (f.count > 0) fail(rule, std::to_string(f.count) + " " + what, f.examples);
  };
  const TopologyReport& t = r.topology;
  if (r.empty()) fail("empty", "the mesh has no faces");
  count_rule("finite", r.non_finite_vertices, "vertices with non-finite coordinates");
  count_rule("valid_indices", t.out_of_range_faces, "faces with a vertex index out of range");
  count_rule("valid_indices", t.repeated_index_faces, "faces repeating a vertex index");
  if (g.require_closed) {
    if (t.boundary_edges.count > 0)
      fail("closed", std::to_string(t.boundary_edges.count) + " boundary edges in " + std::to_string(t.holes.size()) +
                         " holes", t.boundary_edges.examples);
  }
  if (g.require_manifold) {
    count_rule("manifold", t.non_manifold_edges, "non-manifold edges (3 or more faces)");
    count_rule("manifold", t.non_manifold_vertices, "non-manifold vertices (more than one fan)");
    count_rule("duplicate_faces", t.duplicate_faces, "duplicate faces");
  }
  if (g.require_oriented) {
    count_rule("oriented", t.inconsistent_edges, "edges where neighbouring faces disagree on orientation");
    count_rule("outward", r.inward_shells, "shells oriented inward (wrong sign of volume for their nesting)");
  }
  if (g.require_no_self_intersections) {
    if (!r.self_intersections_checked)
      fail("self_intersections", "the self-intersection test was not run");
    else
      count_rule("self_intersections", r.self_intersections.intersecting_pairs, "intersecting face pairs");
  }
  if (g.require_no_near_folds && r.self_intersections_checked)
    count_rule("near_folds", r.self_intersections.near_folds, "near self-intersections (edge-adjacent folds)");
  if (g.require_no_near_contacts && r.self_intersections_checked)
    count_rule("near_contacts", r.self_intersections.near_contacts,
               "near self-intersections (faces nearly touching, or folded onto each other at a vertex)");
  if (g.require_no_degenerate) count_rule("degenerate", r.degenerate_faces, "degenerate faces");
  if (g.require_no_tiny_shells) count_rule("tiny_shells", r.tiny_shells, "tiny shells");
  const QualityStats& q = r.quality;
  auto face_loc = [](int f, const Eigen::Vector3d& p) {
    std::vector<Location> w;
    if (f >= 0) w.push_back(Location{{f, -1}, {-1, -1}, p});
    return w;
  };
  if (q.faces > 0) {
    if (g.min_radius_ratio > 0 && q.radius_ratio_min < g.min_radius_ratio)
      fail("min_radius_ratio", "minimum radius ratio " + fmt(q.radius_ratio_min) + " < " + fmt(g.min_radius_ratio),
           face_loc(q.worst_face, q.worst_face_position_mm));
    if (g.min_radius_ratio_p5 > 0 && q.radius_ratio_p5 < g.min_radius_ratio_p5)
      fail("min_radius_ratio_p5", "5th percentile of radius ratio " + fmt(q.radius_ratio_p5) + " < " +
                                      fmt(g.min_radius_ratio_p5));
    if (g.min_angle_deg > 0 && q.min_angle_deg < g.min_angle_deg)
      fail("min_angle", "minimum angle " + fmt(q.min_angle_deg) + " deg < " + fmt(g.min_angle_deg) + " deg",
           face_loc(q.min_angle_face, q.min_angle_position_mm));
  }
  out.passed = out.violations.empty();
  return out;
}

}  // namespace ctmesh::check
