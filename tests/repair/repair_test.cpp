// repair_mesh() on the defect corpus of tests/check (every fixable case passes the gate
// afterwards, with the right counter), idempotence, bit-for-bit pass-through of clean meshes,
// hole filling quality on a sphere, limits, parameters; and `ctmesh repair` end to end with
// admesh / tetgen agreement on the repaired files.
#include "check/check_mesh.h"
#include "check/measures.h"
#include "core/errors.h"
#include "defects.h"
#include "mc/marching_cubes.h"
#include "meshio/read_mesh.h"
#include "repair/hole_filling.h"
#include "repair/repair.h"
#include "support/shapes.h"
#include "support/test_paths.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <regex>
#include <set>

using namespace ctmesh;
using namespace ctmesh::repair;
using Eigen::Vector3d;

namespace {

bool passes_print(const TriangleMesh& m) {
  return check::apply_gate(check::check_mesh(m), check::GateParams::for_profile(check::Profile::kPrint)).passed;
}

std::string q(const std::filesystem::path& p) { return "'" + p.string() + "'"; }

// The repair table and the output gate's failed rules, for failure messages.
std::string describe(const RepairReport& r) {
  std::string s = format_report(r);
  for (const auto& v : r.output_gate.violations) s += "  FAIL " + v.rule + ": " + v.message + "\n";
  return s;
}

// The counter that must move for each corpus case (empty: the cases the repair cannot fix).
const std::map<std::string, std::string>& expected_counter() {
  static const std::map<std::string, std::string> m = {
      {"hole", "holes_filled"},
      {"flipped_patch", "faces_flipped"},
      {"duplicate_face", "duplicate_faces_removed"},
      {"bow_tie", "vertices_split"},
      {"fin", "fin_faces_removed"},
      {"fold", "self_intersecting_faces_removed"},
      {"t_junction", "t_junctions_split"},
      {"tiny_shell", "components_removed"},
      {"inward_shell", "shells_flipped"},
      {"cavity_wrong_way", "shells_flipped"},
      {"nan_vertex", "invalid_faces_removed"},
      {"overlapping_shells", ""},  // needs a boolean union: left alone and reported
      {"empty", ""},
      {"near_contact", ""},        // passes the print gate: unchanged
  };
  return m;
}

}  // namespace

TEST(Repair, ParamsDefaultsAndValidation) {
  const RepairParams p;
  EXPECT_EQ(p.merge_tolerance_mm, 1e-4);
  EXPECT_EQ(p.max_hole_perimeter_mm, 100.0);
  EXPECT_EQ(p.min_component_volume_mm3, 1.0);
  EXPECT_EQ(p.min_component_fraction, 1e-3);
  EXPECT_EQ(p.max_self_intersection_rounds, 6);
  EXPECT_EQ(p.neighbourhood_rings, 1);
  EXPECT_TRUE(p.resolve_near_self_intersections);
  EXPECT_EQ(p.fairing_iterations, 100);
  EXPECT_EQ(p.shape_radius_ratio, 0.0);
  EXPECT_EQ(p.profile, check::Profile::kPrint);
  EXPECT_NO_THROW(p.validate());
  auto bad = [](auto mutate) {
    RepairParams r;
    mutate(r);
    return r;
  };
  EXPECT_THROW(bad([](RepairParams& r) { r.merge_tolerance_mm = -1; }).validate(), InvalidParameter);
  EXPECT_THROW(bad([](RepairParams& r) { r.max_hole_perimeter_mm = std::nan(""); }).validate(), InvalidParameter);
  EXPECT_THROW(bad([](RepairParams& r) { r.min_component_volume_mm3 = -0.5; }).validate(), InvalidParameter);
  EXPECT_THROW(bad([](RepairParams& r) { r.min_component_fraction = 1.0; }).validate(), InvalidParameter);
  EXPECT_THROW(bad([](RepairParams& r) { r.max_self_intersection_rounds = 21; }).validate(), InvalidParameter);
  EXPECT_THROW(bad([](RepairParams& r) { r.neighbourhood_rings = -1; }).validate(), InvalidParameter);
  EXPECT_THROW(bad([](RepairParams& r) { r.shape_radius_ratio = 0.6; }).validate(), InvalidParameter);
  EXPECT_THROW(bad([](RepairParams& r) { r.check.degenerate_radius_ratio = 2; }).validate(), InvalidParameter);
  try {
    bad([](RepairParams& r) { r.merge_tolerance_mm = -1; }).validate();
  } catch (const InvalidParameter& e) {
    EXPECT_NE(std::string(e.what()).find("merge_tolerance_mm"), std::string::npos);
  }
}

TEST(Repair, CorpusFixedAndIdempotent) {
  for (const auto& dc : test::defect_corpus()) {
    SCOPED_TRACE(dc.name);
    const RepairResult r = repair_mesh(dc.mesh);
    const nlohmann::json j = to_json(r.report);
    const bool clean = !test::fails_print_gate(dc);
    if (clean) {
      EXPECT_TRUE(r.report.input_passed_gate);
      EXPECT_FALSE(r.report.changed);
      EXPECT_EQ(r.mesh.vertices, dc.mesh.vertices);
      EXPECT_EQ(r.mesh.triangles, dc.mesh.triangles);
    } else {
      ASSERT_TRUE(expected_counter().count(dc.name)) << "no expectation for " << dc.name;
      const std::string counter = expected_counter().at(dc.name);
      if (!counter.empty()) {
        EXPECT_TRUE(r.report.output_gate.passed) << describe(r.report);
        EXPECT_TRUE(passes_print(r.mesh));
        EXPECT_GT(j[counter].get<std::size_t>(), 0u) << counter << "\n" << describe(r.report);
        EXPECT_TRUE(r.report.changed);
      } else {
        EXPECT_FALSE(r.report.output_gate.passed);
      }
    }
    // Idempotent: repairing the output changes nothing.
    const RepairResult again = repair_mesh(r.mesh);
    EXPECT_FALSE(again.report.changed) << describe(again.report);
    EXPECT_EQ(again.mesh.vertices, r.mesh.vertices);
    EXPECT_EQ(again.mesh.triangles, r.mesh.triangles);
  }
}

TEST(Repair, SpecificOutcomes) {
  const auto find = [](const std::string& name) { return test::defect_mesh(name); };
  const TriangleMesh sphere = test::icosphere(10.0, 4);
  {  // One face missing: the hole is closed by exactly that triangle again.
    const RepairResult r = repair_mesh(find("hole"));
    EXPECT_EQ(r.report.holes_filled, 1u);
    EXPECT_EQ(r.report.hole_faces_added, 1u);
    EXPECT_EQ(r.report.hole_vertices_added, 0u);
    EXPECT_NEAR(check::signed_volume_mm3(r.mesh), check::signed_volume_mm3(sphere), 1e-9);
  }
  {  // The fin face goes, its apex vertex with it; the cube is back.
    const RepairResult r = repair_mesh(find("fin"));
    EXPECT_EQ(r.report.fin_faces_removed, 1u);
    EXPECT_EQ(r.mesh.triangles.size(), 12u);
    EXPECT_EQ(r.mesh.vertices.size(), 8u);
  }
  {  // Five flipped faces are flipped back (not the other 315).
    const RepairResult r = repair_mesh(find("flipped_patch"));
    EXPECT_EQ(r.report.faces_flipped, 5u);
    EXPECT_EQ(r.mesh.triangles, sphere.triangles);
  }
  {  // The bow-tie vertex becomes two coincident vertices, one per cube.
    const RepairResult r = repair_mesh(find("bow_tie"));
    EXPECT_EQ(r.report.vertices_split, 1u);
    EXPECT_EQ(r.mesh.vertices.size(), 16u);
    EXPECT_EQ(r.check.topology.components.count, 2);
    // The check reports the two coincident vertices as a duplicate pair, at (2, 2, 2).
    ASSERT_EQ(r.check.duplicate_vertices.count, 1u);
    EXPECT_EQ((r.check.duplicate_vertices.examples[0].position_mm - Vector3d(2, 2, 2)).norm(), 0.0);
  }
  {  // The T-junction's neighbour edge is split: 12 + 1 + 1 faces, closed.
    const RepairResult r = repair_mesh(find("t_junction"));
    EXPECT_EQ(r.report.t_junctions_split, 1u);
    EXPECT_EQ(r.mesh.triangles.size(), 14u);
    EXPECT_NEAR(check::signed_volume_mm3(r.mesh), 8.0, 1e-12);
  }
  {  // The tiny shell is removed, the sphere is untouched.
    const RepairResult r = repair_mesh(find("tiny_shell"));
    EXPECT_EQ(r.report.components_removed, 1u);
    EXPECT_EQ(r.mesh.triangles, sphere.triangles);
    EXPECT_EQ(r.mesh.vertices, sphere.vertices);
  }
  {  // NaN vertex: its fan is removed and the hole refilled; the volume stays close.
    const RepairResult r = repair_mesh(find("nan_vertex"));
    EXPECT_GE(r.report.invalid_faces_removed, 5u);
    EXPECT_EQ(r.report.holes_filled, 1u);
    EXPECT_NEAR(check::signed_volume_mm3(r.mesh) / check::signed_volume_mm3(sphere), 1.0, 0.01);
  }
  {  // The fold: the pushed-through vertex is gone, the surface closed and free of intersections.
    const RepairResult r = repair_mesh(find("fold"));
    EXPECT_GE(r.report.self_intersection_rounds, 1u);
    EXPECT_NEAR(check::signed_volume_mm3(r.mesh) / check::signed_volume_mm3(sphere), 1.0, 0.02);
    EXPECT_EQ(r.check.self_intersections.intersecting_pairs.count, 0u);
  }
  {  // Overlapping shells need a boolean union: left alone and reported.
    const RepairResult r = repair_mesh(find("overlapping_shells"));
    EXPECT_GT(r.report.shell_intersections_left, 10u);
    EXPECT_EQ(r.mesh.triangles, find("overlapping_shells").triangles);
    EXPECT_FALSE(r.report.changed);
  }
  {  // Empty: nothing to do, the gate says "empty".
    const RepairResult r = repair_mesh(TriangleMesh{});
    EXPECT_FALSE(r.report.output_gate.passed);
    EXPECT_EQ(r.report.output_gate.violations.at(0).rule, "empty");
  }
  {  // fem profile: the near contact between two shells is reported, not "fixed" by deleting one.
    RepairParams p;
    p.profile = check::Profile::kFem;
    const RepairResult r = repair_mesh(find("near_contact"), p);
    EXPECT_FALSE(r.report.changed) << describe(r.report);
    EXPECT_GT(r.report.shell_intersections_left, 0u);
    EXPECT_FALSE(r.report.output_gate.passed);
  }
  {  // fem profile: a near fold inside one shell (a vertex of the sphere pushed in until its fan
     // lies within 0.05° of flat against a neighbour) is re-meshed.
    TriangleMesh m = sphere;
    // Faces 0 and 1 share an edge; move the far vertex of face 1 onto face 0's plane, reflected
    // across the edge and lifted by 0.05°: a near fold.
    const auto t0 = m.triangles[0];
    int shared_a = -1, shared_b = -1, far = -1;
    for (std::size_t g = 1; g < m.triangles.size() && far < 0; ++g) {
      int n = 0;
      for (int v : m.triangles[g]) n += (v == t0[0] || v == t0[1] || v == t0[2]);
      if (n != 2) continue;
      for (int v : m.triangles[g])
        if (v != t0[0] && v != t0[1] && v != t0[2]) far = v;
        else if (shared_a < 0) shared_a = v;
        else shared_b = v;
    }
    ASSERT_GE(far, 0);
    const int apex0 = t0[0] != shared_a && t0[0] != shared_b ? t0[0] : (t0[1] != shared_a && t0[1] != shared_b ? t0[1] : t0[2]);
    const Vector3d a = m.vertices[shared_a], b = m.vertices[shared_b], c = m.vertices[apex0];
    const Vector3d e = (b - a).normalized();
    const Vector3d u = (c - a) - e * e.dot(c - a);  // from the edge towards face 0's apex
    const Vector3d n = e.cross(u).normalized();
    const double ang = 0.05 * M_PI / 180;
    m.vertices[far] = a + e * e.dot(c - a) * 0.8 + 0.8 * (std::cos(ang) * u + std::sin(ang) * u.norm() * n);
    const check::CheckReport before = check::check_mesh(m);
    const std::size_t flagged = before.self_intersections.near_folds.count + before.self_intersections.intersecting_pairs.count +
                                before.self_intersections.near_contacts.count;
    ASSERT_GT(flagged, 0u);
    RepairParams p;
    p.profile = check::Profile::kFem;
    const RepairResult r = repair_mesh(m, p);
    EXPECT_TRUE(r.report.changed);
    const auto& s = r.check.self_intersections;
    EXPECT_EQ(s.intersecting_pairs.count + s.near_folds.count + s.near_contacts.count, 0u) << describe(r.report);
    EXPECT_TRUE(passes_print(r.mesh));
  }
}

TEST(Repair, PassingMeshesComeBackBitForBit) {
  // Clean shapes, including one with an unreferenced vertex and one that fails only the fem
  // shape thresholds (the coarse torus): not a single bit changes.
  std::vector<TriangleMesh> meshes = {test::icosphere(10, 6), test::torus(10, 3, 48, 4),
                                      test::concat(test::icosphere(10, 4), test::flipped(test::icosphere(5, 4)))};
  TriangleMesh extra = test::icosphere(7, 3);
  extra.vertices.emplace_back(100, 100, 100);
  meshes.push_back(extra);
  for (const auto& m : meshes) {
    RepairParams fem;
    fem.profile = check::Profile::kFem;
    for (const RepairParams& p : {RepairParams{}, fem}) {
      const RepairResult r = repair_mesh(m, p);
      EXPECT_FALSE(r.report.changed);
      EXPECT_EQ(r.mesh.vertices, m.vertices);
      EXPECT_EQ(r.mesh.triangles, m.triangles);
    }
  }
}

TEST(Repair, FillsALargeHoleFairly) {
  // A cap of the r = 10 mm sphere (all faces with a centroid above z = 8) is removed: a hole of
  // perimeter ≈ 2π·6 = 37.7 mm. The patch closes it with triangles of the surrounding size and
  // good shape; the volume comes back to within the cap's volume (the membrane patch is flat).
  TriangleMesh m = test::icosphere(10.0, 12);
  const double full = check::signed_volume_mm3(m);
  std::vector<std::array<int, 3>> kept;
  for (const auto& t : m.triangles)
    if ((m.vertices[t[0]] + m.vertices[t[1]] + m.vertices[t[2]]).z() / 3 < 8.0) kept.push_back(t);
  const std::size_t removed = m.triangles.size() - kept.size();
  m.triangles = kept;
  const RepairResult r = repair_mesh(m);
  EXPECT_TRUE(r.report.output_gate.passed) << describe(r.report);
  EXPECT_EQ(r.report.holes_filled, 1u);
  EXPECT_GT(r.report.hole_vertices_added, 10u);  // refined, not one big fan of slivers
  EXPECT_GT(r.report.hole_faces_added, removed / 3);
  EXPECT_LT(r.report.hole_faces_added, removed * 3);
  // Shape of the new faces: the worst radius ratio stays reasonable.
  double worst = 1.0;
  for (std::size_t f = kept.size(); f < r.mesh.triangles.size(); ++f) {
    const auto& t = r.mesh.triangles[f];
    worst = std::min(worst, check::radius_ratio(r.mesh.vertices[t[0]], r.mesh.vertices[t[1]], r.mesh.vertices[t[2]]));
  }
  EXPECT_GT(worst, 0.3);
  const double cap = M_PI * 2 * 2 * (3 * 10 - 2) / 3;  // spherical cap of height 2 mm
  EXPECT_NEAR(check::signed_volume_mm3(r.mesh), full - cap, 0.5 * cap);
  EXPECT_GT(check::signed_volume_mm3(r.mesh), full - 1.5 * cap);

  // Above the perimeter limit the hole is left and reported; the result is still idempotent.
  RepairParams small;
  small.max_hole_perimeter_mm = 20.0;
  const RepairResult left = repair_mesh(m, small);
  EXPECT_EQ(left.report.holes_left, 1u);
  EXPECT_GT(left.report.largest_hole_left_mm, 2 * M_PI * 6);  // a zig-zag rim is longer than the circle
  EXPECT_LT(left.report.largest_hole_left_mm, 2 * 2 * M_PI * 6);
  EXPECT_FALSE(left.report.output_gate.passed);
  EXPECT_EQ(left.report.output_gate.violations.at(0).rule, "closed");
  EXPECT_EQ(left.mesh.triangles.size(), m.triangles.size());  // only the cap's unused vertices went
  EXPECT_GT(left.report.unreferenced_vertices_removed, 0u);
  EXPECT_FALSE(repair_mesh(left.mesh, small).report.changed);
}

TEST(Repair, MergesWithinToleranceAndRemovesSmallComponents) {
  // A polygon soup: every face has its own three vertices, jittered by up to 2e-5 mm.
  const TriangleMesh s = test::icosphere(10.0, 4);
  TriangleMesh soup;
  int k = 0;
  for (const auto& t : s.triangles) {
    std::array<int, 3> f{};
    for (int i = 0; i < 3; ++i) {
      f[i] = static_cast<int>(soup.vertices.size());
      soup.vertices.push_back(s.vertices[t[i]] + Vector3d(1e-5 * ((k * 7) % 5 - 2) / 2, 0, 0));
      ++k;
    }
    soup.triangles.push_back(f);
  }
  const RepairResult r = repair_mesh(soup);
  EXPECT_EQ(r.report.vertices_merged, soup.vertices.size() - s.vertices.size());
  EXPECT_EQ(r.mesh.vertices.size(), s.vertices.size());
  EXPECT_TRUE(r.report.output_gate.passed);
  RepairParams exact;
  exact.merge_tolerance_mm = 0;
  EXPECT_FALSE(repair_mesh(soup, exact).report.output_gate.passed);

  // A shell of r = 1.2 mm (≈ 7 mm³, above 1 mm³ and above 1e-3 × the 4.1 cm³ sphere) is kept by
  // default and removed at 10 mm³.
  const TriangleMesh two = test::concat(s, test::icosphere(1.2, 3, {30, 0, 0}));
  EXPECT_FALSE(repair_mesh(two).report.changed);
  RepairParams big;
  big.min_component_volume_mm3 = 10.0;
  const RepairResult rr = repair_mesh(two, big);
  EXPECT_EQ(rr.report.components_removed, 1u);
  EXPECT_EQ(rr.mesh.triangles, s.triangles);
}

TEST(Repair, DegenerateNeedles) {
  TriangleMesh m = test::cube(2.0);
  const check::CheckReport before = check::check_mesh(m);
  ASSERT_TRUE(check::apply_gate(before, check::GateParams::for_profile(check::Profile::kPrint)).passed);
  // Split every face at its centroid, then move one centroid to 2e-4 of the way from a corner
  // to the opposite side (≈ 2e-4 mm, beyond the merge tolerance): two faces at that centroid
  // become needles with ρ ≈ 1e-4.
  TriangleMesh s = test::split_at_centroids(m);
  const auto& t0 = m.triangles[0];
  s.vertices[8] = m.vertices[t0[0]] + 2e-4 * ((m.vertices[t0[1]] + m.vertices[t0[2]]) / 2 - m.vertices[t0[0]]);
  const check::CheckReport r0 = check::check_mesh(s);
  ASSERT_GT(r0.degenerate_faces.count, 0u);
  const RepairResult r = repair_mesh(s);
  EXPECT_TRUE(r.report.output_gate.passed) << describe(r.report);
  EXPECT_GT(r.report.degenerate_edges_collapsed, 0u);
  EXPECT_EQ(r.report.vertices_merged, 0u);
  EXPECT_NEAR(check::signed_volume_mm3(r.mesh), 8.0, 1e-9);
  EXPECT_FALSE(repair_mesh(r.mesh).report.changed);
}

TEST(Repair, DegenerateCapsAreFlipped) {
  // Split every face of a cube at its centroid, then move one centroid to 1e-4 mm from the middle
  // of a cube edge: the face on that edge becomes a cap (ρ ≈ 1e-4, an angle near 180°) whose
  // longest side is the cube edge. Flipping that edge with the face across it (on the next side
  // of the cube) gives two fair triangles; the cap is not removed and refilled.
  TriangleMesh m = test::cube(2.0);
  TriangleMesh s = test::split_at_centroids(m);
  const auto& t0 = m.triangles[0];
  const Eigen::Vector3d mid = (m.vertices[t0[0]] + m.vertices[t0[1]]) / 2;
  const Eigen::Vector3d centroid = s.vertices[8];
  s.vertices[8] = mid + 1e-4 * (centroid - mid).normalized();
  const double volume_before = check::signed_volume_mm3(s);
  const check::CheckReport r0 = check::check_mesh(s);
  ASSERT_GT(r0.degenerate_faces.count, 0u);
  const RepairResult r = repair_mesh(s);
  EXPECT_TRUE(r.report.output_gate.passed) << describe(r.report);
  EXPECT_GT(r.report.degenerate_edges_flipped, 0u) << describe(r.report);
  EXPECT_EQ(r.report.degenerate_faces_removed, 0u);
  EXPECT_EQ(r.report.holes_filled, 0u);
  EXPECT_EQ(r.mesh.triangles.size(), s.triangles.size());  // flips keep the face count
  // A flip moves no vertex: the volume changes only by the thin wedge between the two planes.
  EXPECT_NEAR(check::signed_volume_mm3(r.mesh), volume_before, 1e-3);
  EXPECT_FALSE(repair_mesh(r.mesh).report.changed);
}

// The shape pass: on a mesh that passes every rule, faces below shape_radius_ratio (here slivers of
// ρ 0.1–0.3 made by sliding vertices of an icosphere toward a neighbour) get the fixes that keep
// the topology, never a removal; without it the mesh passes and comes back unchanged.
TEST(Repair, ShapePassLiftsSliversWithoutRemovals) {
  TriangleMesh m = test::icosphere(10.0, 4);
  const auto rho_min = [](const TriangleMesh& x) {
    double r = 1;
    for (const auto& t : x.triangles) r = std::min(r, check::radius_ratio(x.vertices[t[0]], x.vertices[t[1]], x.vertices[t[2]]));
    return r;
  };
  const double fair = rho_min(m);
  std::vector<int> neighbour(m.vertices.size(), -1);
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) neighbour[t[k]] = t[(k + 1) % 3];
  for (std::size_t v = 0; v < m.vertices.size(); v += 37) {  // far apart
    const Eigen::Vector3d target = m.vertices[neighbour[v]];
    m.vertices[v] = (m.vertices[v] + 0.85 * (target - m.vertices[v])).normalized() * 10.0;
  }
  const double spoiled = rho_min(m);
  ASSERT_LT(spoiled, 0.3);
  ASSERT_GT(spoiled, 0.1);
  RepairParams p;
  EXPECT_FALSE(repair_mesh(m, p).report.changed) << "the premise: the mesh passes";
  p.shape_radius_ratio = 0.3;
  const RepairResult r = repair_mesh(m, p);
  EXPECT_TRUE(r.report.changed);
  EXPECT_TRUE(r.report.output_gate.passed) << describe(r.report);
  EXPECT_EQ(r.report.degenerate_faces_removed, 0u);
  EXPECT_EQ(r.report.holes_filled, 0u);
  EXPECT_GE(rho_min(r.mesh), 0.3) << "fair " << fair << ", spoiled " << spoiled;
  const check::CheckReport c = check::check_mesh(r.mesh);
  EXPECT_EQ(c.topology.components.count, 1u);
  EXPECT_EQ(c.topology.euler_characteristic, 2);
  EXPECT_NEAR(check::signed_volume_mm3(r.mesh), check::signed_volume_mm3(m), 0.01 * check::signed_volume_mm3(m));
}

TEST(Repair, NeedleOnAThinHandleKeepsTheGenus) {
  // A torus whose tube has three vertices around it: every edge around the tube closes a loop of
  // three edges that is not a face, so collapsing one (what a needle collapse did before it
  // checked the link condition) pinches the handle. One tube vertex is moved to 2 % of the way
  // to its neighbour: the two faces on that edge become needles below the fem bounds. The
  // repair must fix them without changing the genus: by moving vertices along the surface.
  TriangleMesh m = test::torus(10.0, 1.0, 24, 3);
  ASSERT_EQ(check::check_mesh(m).topology.component_info.at(0).genus, std::optional<int>(1));
  m.vertices[1] = m.vertices[0] + 0.02 * (m.vertices[1] - m.vertices[0]);
  RepairParams p;
  p.profile = check::Profile::kFem;
  p.min_radius_ratio = 0.1;
  p.min_angle_deg = 5.0;
  const check::CheckReport before = check::check_mesh(m, p.check);
  ASSERT_LT(before.quality.radius_ratio_min, 0.1);
  const RepairResult r = repair_mesh(m, p);
  EXPECT_TRUE(r.report.output_gate.passed) << describe(r.report);
  const auto& topo = r.check.topology;
  ASSERT_EQ(topo.component_info.size(), 1u) << describe(r.report);
  EXPECT_EQ(topo.component_info[0].genus, std::optional<int>(1)) << describe(r.report);
  EXPECT_TRUE(topo.component_info[0].closed());
  EXPECT_GT(r.report.degenerate_vertices_moved, 0u) << describe(r.report);
  EXPECT_EQ(r.report.degenerate_edges_collapsed, 0u) << describe(r.report);
  EXPECT_EQ(r.report.degenerate_faces_removed, 0u) << describe(r.report);
  EXPECT_EQ(r.mesh.triangles.size(), m.triangles.size());
  EXPECT_GE(r.check.quality.radius_ratio_min, 0.1);
  EXPECT_FALSE(repair_mesh(r.mesh, p).report.changed);
}

TEST(HoleFilling, TwoRimsOfACutTubeCloseAsATube) {
  // A torus with one band of faces round its tube removed: two loops, the rims of an annulus.
  // fill_tube() must close them into a tube: closed, manifold, consistently oriented, genus 1,
  // no intersection, the strip's faces fair.
  const int nu = 24, nv = 8;
  TriangleMesh m = test::torus(10.0, 2.0, nu, nv);
  const TriangleMesh whole = m;
  m.triangles.erase(m.triangles.begin() + 2 * 3 * nv, m.triangles.begin() + 2 * 4 * nv);  // segment 3
  // The loops, as the repair gets them (check::topology(): in the direction of their faces'
  // half-edges).
  const check::TopologyReport cut = check::topology(m);
  ASSERT_EQ(cut.holes.size(), 2u);
  const std::vector<std::vector<int>> loops = {cut.holes[0].vertices, cut.holes[1].vertices};
  ASSERT_EQ(loops[0].size() + loops[1].size(), 2u * nv);
  std::set<std::pair<int, int>> half;
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) half.insert({t[k], t[(k + 1) % 3]});
  std::vector<int> apex[2];
  std::vector<double> len[2];
  for (int l = 0; l < 2; ++l) {
    const auto& loop = loops[l];
    for (std::size_t i = 0; i < loop.size(); ++i) {
      const int a = loop[i], b = loop[(i + 1) % loop.size()];
      int c = -1;
      for (const auto& t : m.triangles)
        for (int k = 0; k < 3; ++k)
          if (t[k] == a && t[(k + 1) % 3] == b) c = t[(k + 2) % 3];
      apex[l].push_back(c);
      len[l].push_back((m.vertices[b] - m.vertices[a]).norm());
    }
  }
  const auto has_edge = [&](int a, int b) { return half.count({a, b}) > 0 || half.count({b, a}) > 0; };
  repair::detail::HolePatch patch;
  ASSERT_TRUE(repair::detail::fill_tube(m, loops[0], loops[1], apex[0], apex[1], len[0], len[1], has_edge,
                                        repair::detail::FillParams{}, patch));
  ASSERT_GE(patch.faces.size(), 2u * nv);
  for (const auto& p : patch.new_vertices) m.vertices.push_back(p);
  for (const auto& t : patch.faces) m.triangles.push_back(t);
  const check::CheckReport c = check::check_mesh(m);
  EXPECT_TRUE(c.closed());
  EXPECT_TRUE(c.manifold());
  EXPECT_TRUE(c.oriented());
  EXPECT_TRUE(c.outward());
  EXPECT_TRUE(c.self_intersection_free());
  ASSERT_EQ(c.topology.component_info.size(), 1u);
  EXPECT_EQ(c.topology.component_info[0].genus, std::optional<int>(1));
  // Here the rings face each other, so the strip is the band that was removed up to its
  // diagonals (the band's quads are not planar): the volume within 1 % (*measured* −0.32 %), and
  // fair faces.
  EXPECT_NEAR(check::signed_volume_mm3(m) / check::signed_volume_mm3(whole), 1.0, 0.01);
  EXPECT_GT(c.quality.radius_ratio_min, 0.5);
  // Loops that share a vertex are no tube.
  std::vector<int> shared = loops[1];
  shared[0] = loops[0][0];
  EXPECT_FALSE(repair::detail::fill_tube(m, loops[0], shared, apex[0], apex[1], len[0], len[1], has_edge,
                                         repair::detail::FillParams{}, patch));
}

TEST(Repair, FoldThroughAThinTubeIsRefilledAsATube) {
  // A torus whose tube (radius 1 mm, six vertices round it) has one vertex pushed through to the
  // far wall: its faces cross the opposite ones. The neighbourhood removed around the crossing
  // pairs wraps round the tube, an annulus; closing its two rims by two discs (what the repair
  // did before the tubes, *measured*: genus 0) cuts the handle. They are closed by one tube.
  TriangleMesh m = test::torus(10.0, 1.0, 48, 6);
  const Vector3d centre(10.0, 0.0, 0.0);  // the tube's axis at vertex 0
  m.vertices[0] = centre + (m.vertices[0] - centre) * (1.0 - 2.5);
  const check::CheckReport before = check::check_mesh(m);
  ASSERT_GT(before.self_intersections.intersecting_pairs.count, 0u);
  const RepairResult r = repair_mesh(m);
  EXPECT_TRUE(r.report.output_gate.passed) << describe(r.report);
  EXPECT_GT(r.report.self_intersecting_faces_removed, 0u);
  EXPECT_GE(r.report.tubes_filled, 1u) << describe(r.report);
  EXPECT_EQ(r.report.holes_filled, 2 * r.report.tubes_filled) << describe(r.report);
  const auto& topo = r.check.topology;
  ASSERT_EQ(topo.component_info.size(), 1u) << describe(r.report);
  EXPECT_EQ(topo.component_info[0].genus, std::optional<int>(1)) << describe(r.report);
  EXPECT_TRUE(r.check.self_intersection_free());
  EXPECT_TRUE(r.check.outward());
  // The tube is about where the torus was: the volume within 10 % of the torus mesh's (*measured*
  // −5.7 %: 44 faces, three segments of the tube, came out, and the tube across them is straight).
  EXPECT_NEAR(check::signed_volume_mm3(r.mesh) / check::signed_volume_mm3(test::torus(10.0, 1.0, 48, 6)), 1.0, 0.10);
  EXPECT_FALSE(repair_mesh(r.mesh).report.changed);
}

// A theta of thin rods (a ring of radius 6 mm and its diameter, rod radius 0.9 mm, genus 2)
// from marching cubes at 0.8 mm voxels: about eight vertices round each rod.
TriangleMesh theta_of_rods() {
  const double R = 6.0, r = 0.9, h = 0.8;
  const int n = 22, nz = 6;
  Volume vol;
  vol.grid = Grid::uniform(n, n, nz, h, h, h);
  vol.values.resize(vol.grid.voxel_count());
  const Vector3d c((n - 1) * h / 2, (n - 1) * h / 2, (nz - 1) * h / 2);
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const Vector3d p = vol.grid.grid_mm(i, j, k) - c;
        const double ring = std::hypot(std::hypot(p.x(), p.y()) - R, p.z());
        const double t = std::clamp(p.x(), -R, R);
        const double diameter = (p - Vector3d(t, 0.0, 0.0)).norm();
        vol.values[vol.grid.index(i, j, k)] = static_cast<float>(1000.0 * (r - std::min(ring, diameter)));
      }
  mc::McParams mp;
  mp.threshold = 0.0;
  TriangleMesh m = mc::marching_cubes(vol, mp).mesh;
  for (auto& v : m.vertices) v -= c;
  return m;
}

// The vertex on top of the theta where the diameter meets the ring, pushed through the bottom.
void fold_at_the_junction(TriangleMesh& m) {
  const Vector3d top(6.0, 0.0, 0.9);
  const auto nearest = std::min_element(m.vertices.begin(), m.vertices.end(), [&](const Vector3d& a, const Vector3d& b) {
    return (a - top).norm() < (b - top).norm();
  });
  ASSERT_LT((*nearest - top).norm(), 0.5);
  *nearest += 2.4 * (Vector3d(6.0, 0.0, 0.0) - *nearest);
}

TEST(Repair, FoldAtABranchingIsRefilledAsABranchedSurface) {
  // The vertex on top of the theta where the diameter meets the ring is pushed through the
  // bottom: faces cross there. With two rings of neighbourhood the removal round the crossing
  // pairs covers the junction, a sphere with three holes (one on each rod). Three discs (what the
  // repair did before, *measured*: genus 0) or a tube and a disc cut both handles; the repair
  // joins the first two rims by a tube and the third to a hole cut into it.
  TriangleMesh m = theta_of_rods();
  ASSERT_EQ(check::topology(m).component_info.at(0).genus, std::optional<int>(2));
  const double volume = check::signed_volume_mm3(m);
  ASSERT_NO_FATAL_FAILURE(fold_at_the_junction(m));
  ASSERT_GT(check::check_mesh(m).self_intersections.intersecting_pairs.count, 0u);
  RepairParams p;
  p.neighbourhood_rings = 2;
  const RepairResult r = repair_mesh(m, p);
  EXPECT_TRUE(r.report.output_gate.passed) << describe(r.report);
  EXPECT_GE(r.report.branches_joined, 1u) << describe(r.report);
  EXPECT_EQ(r.report.tubes_filled, r.report.branches_joined + 1) << describe(r.report);
  const auto& topo = r.check.topology;
  ASSERT_EQ(topo.component_info.size(), 1u) << describe(r.report);
  EXPECT_EQ(topo.component_info[0].genus, std::optional<int>(2)) << describe(r.report);
  EXPECT_TRUE(r.check.self_intersection_free());
  EXPECT_TRUE(r.check.outward());
  // About where the rods were: 98 of 996 faces came out round the junction, and the tubes across
  // them are straight (*measured* −9.7 %).
  EXPECT_NEAR(check::signed_volume_mm3(r.mesh) / volume, 1.0, 0.15);
  EXPECT_FALSE(repair_mesh(r.mesh, p).report.changed);
}

TEST(Repair, RulesThatKeepHandlesAreDroppedWhenTheyDoNotPay) {
  // The same fold with five rings of neighbourhood: on this small mesh the branched refills
  // cross again and again, the later rounds' growing removals take every face (*measured*), and
  // the gate fails. The repair then runs again without the rules that keep handles: one removal,
  // three discs, genus 0, and the gate passes (as before those rules).
  TriangleMesh m = theta_of_rods();
  const double volume = check::signed_volume_mm3(m);
  ASSERT_NO_FATAL_FAILURE(fold_at_the_junction(m));
  RepairParams p;
  p.neighbourhood_rings = 5;
  const RepairResult r = repair_mesh(m, p);
  EXPECT_TRUE(r.report.handle_rules_dropped) << describe(r.report);
  EXPECT_TRUE(r.report.output_gate.passed) << describe(r.report);
  EXPECT_EQ(r.report.branches_joined, 0u);
  EXPECT_EQ(r.report.self_intersection_rounds, 1u) << describe(r.report);
  ASSERT_EQ(r.check.topology.component_info.size(), 1u);
  EXPECT_TRUE(r.check.self_intersection_free());
  EXPECT_GT(check::signed_volume_mm3(r.mesh) / volume, 0.6);  // *measured* 0.74
  const nlohmann::json j = to_json(r.report);
  EXPECT_TRUE(j.at("handle_rules_dropped").get<bool>());
  EXPECT_NE(format_report(r.report).find("without the rules that keep handles"), std::string::npos);
}

TEST(RepairCli, RepairsWritesAndGates) {
  if (!std::filesystem::exists(test::ctmesh_exe()))
    GTEST_SKIP() << "the ctmesh executable is not built: " << test::ctmesh_exe().string();
  const auto dir = test::scratch_dir();
  TriangleMesh holed = test::icosphere(10, 6);
  holed.triangles.erase(holed.triangles.begin() + 100);
  test::write_ascii_stl((dir / "hole.stl").string(), holed);
  std::string out;
  const std::string exe = q(test::ctmesh_exe());
  EXPECT_EQ(test::run_command(exe + " repair " + q(dir / "hole.stl") + " -o " + q(dir / "fixed.stl") + " --report " +
                                  q(dir / "r.json"),
                              &out),
            0)
      << out;
  EXPECT_NE(out.find("holes_filled"), std::string::npos) << out;
  EXPECT_NE(out.find("PASSED"), std::string::npos) << out;
  std::ifstream in(dir / "r.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["repair"]["holes_filled"], 1);
  EXPECT_TRUE(j["gate"]["passed"].get<bool>());
  EXPECT_EQ(test::run_command(exe + " check --quiet " + q(dir / "fixed.stl")), 0);
  // --json on stdout.
  std::string js;
  EXPECT_EQ(test::run_command(exe + " repair --json " + q(dir / "hole.stl") + " -o " + q(dir / "fixed.ply"), &js), 0);
  EXPECT_NE(js.find("\"holes_filled\": 1"), std::string::npos) << js;
  // A hole above --max-hole-mm stays: written, exit 1.
  EXPECT_EQ(test::run_command(exe + " repair --quiet " + q(dir / "hole.stl") + " -o " + q(dir / "left.stl") +
                              " --max-hole-mm 0.1", &out),
            1)
      << out;
  EXPECT_TRUE(std::filesystem::exists(dir / "left.stl"));
  // Bad input 2, bad output folder 3, bad option 2.
  { std::ofstream(dir / "empty.stl"); }
  EXPECT_EQ(test::run_command(exe + " repair " + q(dir / "empty.stl") + " -o " + q(dir / "x.stl"), &out), 2);
  EXPECT_NE(out.find("empty.stl"), std::string::npos) << out;
  EXPECT_EQ(test::run_command(exe + " repair " + q(dir / "hole.stl") + " -o " + q(dir / "no/such/x.stl")), 3);
  EXPECT_EQ(test::run_command(exe + " repair " + q(dir / "hole.stl") + " -o " + q(dir / "x.stl") +
                              " --merge-tolerance-mm -1"),
            2);
  EXPECT_EQ(test::run_command(exe + " repair " + q(dir / "hole.stl") + " -o " + q(dir / "x.xyz")), 2);
}

TEST(RepairCli, RepairedCorpusAgreesWithAdmeshAndTetgen) {
  if (!std::filesystem::exists(test::ctmesh_exe()))
    GTEST_SKIP() << "the ctmesh executable is not built: " << test::ctmesh_exe().string();
  const bool admesh = test::have_program("admesh"), tetgen = test::have_program("tetgen");
  if (!admesh && !tetgen) GTEST_SKIP() << "neither 'admesh' nor 'tetgen' is installed";
  const auto dir = test::scratch_dir();
  int tetgen_checked = 0;
  for (const auto& dc : test::defect_corpus()) {
    if (test::not_representable_in_stl(dc)) continue;
    SCOPED_TRACE(dc.name);
    const auto in = dir / (dc.name + ".stl"), out = dir / (dc.name + ".fixed.stl");
    test::write_ascii_stl(in.string(), dc.mesh);
    std::string log;
    const int code = test::run_command(q(test::ctmesh_exe()) + " repair --quiet --ascii --profile fem " + q(in) +
                                           " -o " + q(out) + " --report " + q(dir / (dc.name + ".json")),
                                       &log);
    ASSERT_TRUE(code == 0 || code == 1) << code << " " << log;
    std::ifstream rj(dir / (dc.name + ".json"));
    const nlohmann::json j = nlohmann::json::parse(rj);
    // admesh matches edges only: compare with "no boundary edge, no edge with 3+ faces".
    const bool closed = j["output_check"]["boundary_edges"]["count"] == 0 &&
                        j["output_check"]["non_manifold_edges"]["count"] == 0;
    if (admesh) {
      std::string a;
      test::run_command("admesh -e " + q(out), &a);
      auto count = [&a](const std::string& label) {
        std::smatch mm;
        return std::regex_search(a, mm, std::regex(label + "\\s*[:=]\\s*(-?[0-9]+)")) ? std::stol(mm[1]) : -1L;
      };
      const long open = count("Facets with 1 disconnected edge") + count("Facets with 2 disconnected edges") +
                        count("Facets with 3 disconnected edges");
      EXPECT_EQ(open == 0, closed) << a;
      EXPECT_EQ(count("Backwards edges") == 0, j["output_check"]["oriented"].get<bool>()) << a;
    }
    if (tetgen && code == 0) {
      std::string t;
      test::run_command("cd " + q(dir) + " && tetgen -d " + q(out), &t);
      EXPECT_NE(t.find("No faces are intersecting"), std::string::npos) << t;
      ++tetgen_checked;
    }
  }
  if (tetgen) {
    EXPECT_GE(tetgen_checked, 10);
  }
}


TEST(RepairCli, TetraRepairOption) {
  if (!std::filesystem::exists(test::ctmesh_exe()))
    GTEST_SKIP() << "the ctmesh executable is not built: " << test::ctmesh_exe().string();
  const auto dir = test::scratch_dir();
  TriangleMesh holed = test::icosphere(10, 6);
  holed.triangles.erase(holed.triangles.begin() + 7);
  test::write_ascii_stl((dir / "hole.stl").string(), holed);
  const std::string exe = q(test::ctmesh_exe());
  std::string out;
  // Refused by the fem gate without --repair (nothing written) ...
  EXPECT_EQ(test::run_command(exe + " tetra --quiet " + q(dir / "hole.stl") + " -o " + q(dir / "a.inp"), &out), 1) << out;
  EXPECT_FALSE(std::filesystem::exists(dir / "a.inp"));
  // ... meshed with it, and the report says what the repair changed.
  EXPECT_EQ(test::run_command(exe + " tetra " + q(dir / "hole.stl") + " -o " + q(dir / "b.inp") + " --repair --report " +
                                  q(dir / "t.json"),
                              &out),
            0)
      << out;
  EXPECT_NE(out.find("repaired before the gate"), std::string::npos) << out;
  std::ifstream in(dir / "t.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["repair"]["holes_filled"], 1);
  EXPECT_TRUE(j["gate"]["passed"].get<bool>());
  EXPECT_TRUE(std::filesystem::exists(dir / "b.inp"));
}
