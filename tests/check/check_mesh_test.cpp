// check_mesh() on the defect corpus (each defect found by exactly the right checks), the
// self-intersection broad phase against brute force, near folds, statistics and the gate.
#include "check/check_mesh.h"
#include "check/predicates.h"
#include "check/self_intersections.h"
#include "core/errors.h"
#include "defects.h"
#include "support/shapes.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>

using namespace ctmesh;
using namespace ctmesh::check;
using Eigen::Vector3d;

namespace {

std::set<std::string> checks_fired(const CheckReport& r) {
  std::set<std::string> s;
  const TopologyReport& t = r.topology;
  auto add = [&s](const char* name, const Finding& f) {
    if (f.count > 0) s.insert(name);
  };
  add("out_of_range_faces", t.out_of_range_faces);
  add("repeated_index_faces", t.repeated_index_faces);
  add("duplicate_faces", t.duplicate_faces);
  add("unreferenced_vertices", t.unreferenced_vertices);
  add("boundary_edges", t.boundary_edges);
  add("non_manifold_edges", t.non_manifold_edges);
  add("inconsistent_edges", t.inconsistent_edges);
  add("non_manifold_vertices", t.non_manifold_vertices);
  add("t_junctions", t.t_junctions);
  add("non_finite_vertices", r.non_finite_vertices);
  add("duplicate_vertices", r.duplicate_vertices);
  add("degenerate_faces", r.degenerate_faces);
  add("inward_shells", r.inward_shells);
  add("tiny_shells", r.tiny_shells);
  add("self_intersections", r.self_intersections.intersecting_pairs);
  add("near_folds", r.self_intersections.near_folds);
  add("near_contacts", r.self_intersections.near_contacts);
  if (r.empty()) s.insert("empty");
  return s;
}

std::string join(const std::set<std::string>& s) {
  std::string out;
  for (const auto& x : s) out += x + " ";
  return out;
}

}  // namespace

TEST(CheckMesh, DefectCorpusEachFoundByExactlyTheRightCheck) {
  for (const auto& dc : test::defect_corpus()) {
    const CheckReport r = check_mesh(dc.mesh);
    EXPECT_EQ(join(checks_fired(r)), join(dc.expected)) << dc.name;
    const GateResult g = apply_gate(r, GateParams::for_profile(Profile::kPrint));
    EXPECT_EQ(g.passed, !test::fails_print_gate(dc)) << dc.name;
    // fem adds the near rules: a corpus case fails it iff it has any defect.
    const GateParams fem_structure = [] {
      GateParams f = GateParams::for_profile(Profile::kFem);
      f.min_radius_ratio = f.min_radius_ratio_p5 = f.min_angle_deg = 0;
      return f;
    }();
    EXPECT_EQ(apply_gate(r, fem_structure).passed, dc.expected.empty()) << dc.name;
  }
}

TEST(CheckMesh, LocatesTheDefects) {
  const auto find = [](const std::string& name) { return test::defect_mesh(name); };
  {
    const CheckReport r = check_mesh(find("t_junction"));
    ASSERT_EQ(r.topology.t_junctions.count, 1u);
    EXPECT_NEAR((r.topology.t_junctions.examples[0].position_mm - Vector3d(1, 1, 0)).norm(), 0.0, 1e-15);
    ASSERT_EQ(r.topology.holes.size(), 1u);
    EXPECT_NEAR(r.topology.holes[0].perimeter_mm, 4 * std::sqrt(2.0), 1e-12);
    // The touching point reported for the self-intersection is the split point itself.
    ASSERT_GE(r.self_intersections.intersecting_pairs.count, 1u);
    EXPECT_NEAR((r.self_intersections.intersecting_pairs.examples[0].position_mm - Vector3d(1, 1, 0)).norm(), 0.0, 1e-12);
  }
  {
    const CheckReport r = check_mesh(find("nan_vertex"));
    ASSERT_EQ(r.non_finite_vertices.count, 1u);
    EXPECT_EQ(r.non_finite_vertices.examples[0].vertices[0], 7);
  }
  {
    const CheckReport r = check_mesh(find("overlapping_shells"));
    EXPECT_GT(r.self_intersections.intersecting_pairs.count, 10u);
    // Every reported position lies on both spheres' intersection circle (x = 5, |yz| = √75),
    // up to the chordal error of the tessellation.
    for (const auto& l : r.self_intersections.intersecting_pairs.examples) {
      EXPECT_NEAR(l.position_mm.norm(), 10.0, 0.3);
      EXPECT_NEAR((l.position_mm - Vector3d(10, 0.3, 0.2)).norm(), 10.0, 0.3);
      EXPECT_NE(r.topology.components.face_component[l.faces[0]], r.topology.components.face_component[l.faces[1]]);
    }
  }
  {
    const CheckReport r = check_mesh(find("clean_cavity"));
    ASSERT_EQ(r.nesting_depth.size(), 2u);
    EXPECT_EQ(r.nesting_depth[0], 0);
    EXPECT_EQ(r.nesting_depth[1], 1);
    EXPECT_NEAR(r.volume_mm3, r.topology.component_info[0].signed_volume_mm3 + r.topology.component_info[1].signed_volume_mm3,
                1e-9);
  }
}

// A crumpled sphere: vertices moved randomly by up to 60 % of the edge length, so that many
// non-adjacent and adjacent faces intersect.
TriangleMesh crumpled_sphere(std::mt19937& rng) {
  TriangleMesh m = test::icosphere(10.0, 6);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (auto& p : m.vertices) p += 1.2 * Vector3d{u(rng), u(rng), u(rng)};
  return m;
}

TEST(CheckMesh, BroadPhaseMatchesBruteForce) {
  // The tree must find exactly the brute-force pairs.
  std::mt19937 rng(7);
  TriangleMesh m = crumpled_sphere(rng);
  CheckParams params;
  params.max_examples = 1000000;
  params.near_fold_deg = 0;
  const CheckReport r = check_mesh(m, params);
  std::size_t brute = 0;
  const int nf = static_cast<int>(m.triangles.size());
  for (int f = 0; f < nf; ++f)
    for (int g = f + 1; g < nf; ++g) {
      const auto &a = m.triangles[f], &b = m.triangles[g];
      int shared = 0, sa = -1, sb = -1, sa2 = -1, sb2 = -1;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          if (a[i] == b[j]) {
            if (shared == 0) { sa = i; sb = j; } else { sa2 = i; sb2 = j; }
            ++shared;
          }
      const auto& P = m.vertices;
      bool hit = false;
      if (shared == 0) {
        hit = triangles_intersect(P[a[0]], P[a[1]], P[a[2]], P[b[0]], P[b[1]], P[b[2]]);
      } else if (shared == 1) {
        hit = segment_triangle_intersect(P[a[(sa + 1) % 3]], P[a[(sa + 2) % 3]], P[b[0]], P[b[1]], P[b[2]]) ||
              segment_triangle_intersect(P[b[(sb + 1) % 3]], P[b[(sb + 2) % 3]], P[a[0]], P[a[1]], P[a[2]]);
      } else {
        // Shared edge: intersect only when coplanar and folded; random coordinates never are.
        (void)sa2;
        (void)sb2;
        hit = orient3d(P[a[0]], P[a[1]], P[a[2]], P[b[3 - sb - sb2]]) == 0;
      }
      brute += hit;
    }
  EXPECT_GT(brute, 0u);
  EXPECT_EQ(r.self_intersections.intersecting_pairs.count, brute);
  EXPECT_LT(r.self_intersections.candidate_pairs, static_cast<std::size_t>(nf) * 40);
}

// The local re-test of the optimisation: after moving some vertices of a crumpled sphere, the
// pairs kept from the last whole test (no changed face) plus intersecting_pairs_near() must be
// exactly the pairs of a new whole test.
// Kept pairs plus a local re-test after random moves equal a whole test: for intersections only,
// and with near folds and near contacts at an absolute distance.
static void local_retest_matches_whole_test(const SelfIntersectionParams* near) {
  std::mt19937 rng(11);
  TriangleMesh m = crumpled_sphere(rng);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  SelfIntersectionParams sip;
  if (near) {
    sip = *near;
  } else {
    sip.near_fold_deg = 0;
    sip.near_contact_rel = 0;
  }
  sip.max_examples = 1000000;
  const auto local_test = [&](const std::vector<std::uint8_t>& changed) {
    return near ? intersecting_pairs_near(m, changed, *near) : intersecting_pairs_near(m, changed);
  };
  auto whole = [&] {
    std::vector<std::array<int, 2>> pairs;
    const auto rep = find_self_intersections(m, sip);
    for (const Finding* f : {&rep.intersecting_pairs, &rep.near_folds, &rep.near_contacts})
      for (const auto& loc : f->examples) pairs.push_back({loc.faces[0], loc.faces[1]});
    std::sort(pairs.begin(), pairs.end());
    return pairs;
  };
  std::vector<std::array<int, 2>> last = whole();
  ASSERT_GT(last.size(), 20u);
  EXPECT_TRUE(local_test(std::vector<std::uint8_t>(m.triangles.size(), 0)).empty());
  for (int round = 0; round < 4; ++round) {
    // Move 3 % of the vertices; the faces around them are the changed ones.
    std::vector<std::uint8_t> changed(m.triangles.size(), 0), moved(m.vertices.size(), 0);
    for (std::size_t v = 0; v < m.vertices.size(); ++v)
      if (std::uniform_int_distribution<int>(0, 99)(rng) < 3) {
        m.vertices[v] += 1.5 * Vector3d{u(rng), u(rng), u(rng)};
        moved[v] = 1;
      }
    for (std::size_t f = 0; f < m.triangles.size(); ++f)
      for (int v : m.triangles[f]) changed[f] |= moved[static_cast<std::size_t>(v)];
    std::vector<std::array<int, 2>> local;
    for (const auto& pr : last)
      if (!changed[static_cast<std::size_t>(pr[0])] && !changed[static_cast<std::size_t>(pr[1])]) local.push_back(pr);
    const auto retest = local_test(changed);
    // intersecting_pairs_near_local(): the same pairs, here with the moved faces spread over the
    // whole mesh (its grid of cells near them decides which faces are queried).
    SelfIntersectionParams local_params;
    if (near) {
      local_params = *near;
    } else {
      local_params.near_fold_deg = 0;
      local_params.near_contact_mm = local_params.near_contact_rel = 0;
    }
    EXPECT_EQ(intersecting_pairs_near_local(m, changed, local_params), retest) << "round " << round;
    for (const auto& pr : retest) EXPECT_TRUE(changed[static_cast<std::size_t>(pr[0])] || changed[static_cast<std::size_t>(pr[1])]);
    local.insert(local.end(), retest.begin(), retest.end());
    std::sort(local.begin(), local.end());
    last = whole();
    EXPECT_EQ(local, last) << "round " << round;
  }
  EXPECT_THROW(intersecting_pairs_near(m, {1, 0}), InvalidInput);
}

TEST(CheckMesh, LocalReTestMatchesAWholeTest) { local_retest_matches_whole_test(nullptr); }

TEST(CheckMesh, LocalReTestWithNearTolerancesMatchesAWholeTest) {
  SelfIntersectionParams absolute;  // a contact distance in mm
  absolute.near_fold_deg = 5.0;
  absolute.near_contact_mm = 0.05;
  absolute.near_contact_rel = 0;
  local_retest_matches_whole_test(&absolute);
  SelfIntersectionParams relative;  // relative to the bounding box of all tested faces
  relative.near_fold_deg = 5.0;
  relative.near_contact_mm = 0;
  relative.near_contact_rel = 2e-3;
  local_retest_matches_whole_test(&relative);
  SelfIntersectionParams bad;
  bad.near_fold_deg = 91.0;
  EXPECT_THROW(intersecting_pairs_near(TriangleMesh{}, {}, bad), InvalidParameter);
}

TEST(CheckMesh, NearFoldAndExactFold) {
  // Two faces on the edge (0,0,0)–(1,0,0); the second opens by 0.05° from the first.
  const double a = 0.05 * M_PI / 180;
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {0.5, std::cos(a), std::sin(a)}};
  m.triangles = {{0, 1, 2}, {1, 0, 3}};
  CheckReport r = check_mesh(m);
  EXPECT_EQ(r.self_intersections.near_folds.count, 1u);
  EXPECT_EQ(r.self_intersections.intersecting_pairs.count, 0u);
  // At 0.2° it is no longer near (tolerance 0.1°).
  const double b = 0.2 * M_PI / 180;
  m.vertices[3] = {0.5, std::cos(b), std::sin(b)};
  EXPECT_EQ(check_mesh(m).self_intersections.near_folds.count, 0u);
  // Exactly coplanar on the same side: a real (folded) intersection.
  m.vertices[3] = {0.3, 1, 0};
  r = check_mesh(m);
  EXPECT_EQ(r.self_intersections.intersecting_pairs.count, 1u);
  EXPECT_EQ(r.self_intersections.near_folds.count, 0u);
  // Coplanar on the other side: flat, fine.
  m.vertices[3] = {0.3, -1, 0};
  EXPECT_EQ(check_mesh(m).self_intersections.intersecting_pairs.count, 0u);
}

TEST(CheckMesh, NearContacts) {
  // Two faces sharing the origin: A in z = 0, B tilted by ≈ 0.006° and inside A's wedge (its
  // sides at 16.7° and 73.3°, A's at 0° and 90°). They meet only at the origin.
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 0.3, 1e-4}, {0.3, 1, 1e-4}};
  m.triangles = {{0, 1, 2}, {0, 3, 4}};
  CheckReport r = check_mesh(m);
  EXPECT_EQ(r.self_intersections.intersecting_pairs.count, 0u);
  ASSERT_EQ(r.self_intersections.near_contacts.count, 1u);
  EXPECT_EQ(r.self_intersections.near_contacts.examples[0].vertices[0], 0);
  EXPECT_FALSE(apply_gate(r, GateParams::for_profile(Profile::kFem)).violations.empty());
  // Tilted by ≈ 1°: no longer near (tolerance 0.1°).
  m.vertices[3].z() = m.vertices[4].z() = 0.0227;
  EXPECT_EQ(check_mesh(m).self_intersections.near_contacts.count, 0u);
  // A flat fan (coplanar, wedges side by side) is fine.
  m.vertices[3] = {0, 1, 0};
  m.vertices[4] = {-1, 0, 0};
  m.triangles[1] = {0, 2, 4};
  EXPECT_EQ(check_mesh(m).self_intersections.near_contacts.count, 0u);

  // Disjoint faces: parallel squares' triangles 1 µm apart (diagonal ≈ 1.4 mm, so the default
  // distance is 1.4e-6 mm) are near; 10 µm apart they are not; the absolute field overrides.
  TriangleMesh d;
  d.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0.2, 0.2, 1e-6}, {0.8, 0.2, 1e-6}, {0.2, 0.8, 1e-6}};
  d.triangles = {{0, 1, 2}, {3, 4, 5}};
  r = check_mesh(d);
  ASSERT_EQ(r.self_intersections.near_contacts.count, 1u);
  EXPECT_NEAR(r.self_intersections.near_contacts.examples[0].position_mm.z(), 0.5e-6, 1e-9);
  for (int v = 3; v < 6; ++v) d.vertices[v].z() = 1e-5;
  EXPECT_EQ(check_mesh(d).self_intersections.near_contacts.count, 0u);
  CheckParams wide;
  wide.near_contact_mm = 1e-4;
  EXPECT_EQ(check_mesh(d, wide).self_intersections.near_contacts.count, 1u);
  wide.near_contact_rel = 0.5;
  EXPECT_THROW(check_mesh(d, wide), InvalidParameter);
}

TEST(CheckMesh, DegenerateFacesAndStatistics) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0.5, std::sqrt(3.0) / 2, 0}, {3, 0, 0}, {4, 0, 0}, {5, 1e-5, 0}};
  m.triangles = {{0, 1, 2}, {3, 4, 5}};  // equilateral, and a needle with ρ ≈ 4e-5
  CheckParams p;
  p.radius_ratio_bins = 20;
  const CheckReport r = check_mesh(m, p);
  EXPECT_EQ(r.degenerate_faces.count, 1u);
  EXPECT_EQ(r.degenerate_faces.examples.at(0).faces[0], 1);
  EXPECT_EQ(r.quality.faces, 2u);
  EXPECT_EQ(r.quality.worst_face, 1);
  EXPECT_NEAR(r.quality.radius_ratio_min, radius_ratio(m.vertices[3], m.vertices[4], m.vertices[5]), 1e-15);
  ASSERT_EQ(r.quality.radius_ratio_histogram.size(), 20u);
  EXPECT_EQ(r.quality.radius_ratio_histogram.front(), 1u);
  EXPECT_EQ(r.quality.radius_ratio_histogram.back(), 1u);
  EXPECT_NEAR(r.quality.edge_min_mm, 1.0, 1e-12);
  EXPECT_NEAR(r.quality.min_angle_deg, min_angle_deg(m.vertices[3], m.vertices[4], m.vertices[5]), 1e-12);
  EXPECT_NEAR(r.area_mm2, std::sqrt(3.0) / 4 + 0.5e-5, 1e-12);
}

TEST(CheckMesh, SphereStatistics) {
  const TriangleMesh s = test::icosphere(10.0, 8);
  const CheckReport r = check_mesh(s);
  const GateResult g = apply_gate(r, GateParams::for_profile(Profile::kFem));
  EXPECT_TRUE(g.passed) << format_report(r, &g);
  EXPECT_GT(r.quality.radius_ratio_min, 0.8);  // geodesic spheres are nearly equilateral
  EXPECT_GE(r.quality.radius_ratio_p5, r.quality.radius_ratio_min);
  EXPECT_LE(r.quality.radius_ratio_p5, r.quality.radius_ratio_median);
  std::size_t total = 0;
  for (auto n : r.quality.radius_ratio_histogram) total += n;
  EXPECT_EQ(total, s.triangles.size());
  EXPECT_NEAR(r.bbox.extent_mm().x(), 20.0, 1e-9);
  EXPECT_EQ(r.topology.component_info[0].genus.value_or(-1), 0);
  const nlohmann::json j = to_json(r);
  EXPECT_EQ(j["quality"]["radius_ratio"]["histogram"].size(), 10u);
  EXPECT_EQ(j["components"][0]["nesting_depth"], 0);
  EXPECT_TRUE(j["self_intersection_free"].get<bool>());
}

TEST(Gate, RulesThresholdsAndOverrides) {
  TriangleMesh m = test::icosphere(10.0, 4);
  m.triangles.erase(m.triangles.begin());
  const CheckReport r = check_mesh(m);
  GateParams print = GateParams::for_profile(Profile::kPrint);
  GateResult g = apply_gate(r, print);
  ASSERT_FALSE(g.passed);
  ASSERT_EQ(g.violations.size(), 1u);
  EXPECT_EQ(g.violations[0].rule, "closed");
  EXPECT_FALSE(g.violations[0].where.empty());
  print.require_closed = false;
  EXPECT_TRUE(apply_gate(r, print).passed);

  // fem thresholds on a clean but coarse mesh: the torus with 48 × 4 segments has long thin faces.
  const CheckReport t = check_mesh(test::torus(10, 3, 48, 4));
  EXPECT_TRUE(apply_gate(t, GateParams::for_profile(Profile::kPrint)).passed);
  GateParams fem = GateParams::for_profile(Profile::kFem);
  g = apply_gate(t, fem);
  EXPECT_FALSE(g.passed);
  bool saw_rr = false;
  for (const auto& v : g.violations) saw_rr = saw_rr || v.rule.rfind("min_", 0) == 0;
  EXPECT_TRUE(saw_rr) << nlohmann::json(to_json(g)).dump();
  fem.min_radius_ratio = 0;
  fem.min_radius_ratio_p5 = 0;
  fem.min_angle_deg = 0;
  EXPECT_TRUE(apply_gate(t, fem).passed);

  EXPECT_FALSE(apply_gate(check_mesh(TriangleMesh{}), print).passed);
  EXPECT_EQ(apply_gate(check_mesh(TriangleMesh{}), print).violations.at(0).rule, "empty");
  GateParams bad;
  bad.min_angle_deg = 70;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  EXPECT_THROW(parse_profile("cnc"), InvalidParameter);
  EXPECT_EQ(parse_profile("fem"), Profile::kFem);
  CheckParams cp;
  cp.degenerate_radius_ratio = 1.5;
  EXPECT_THROW(cp.validate(), InvalidParameter);
  // Skipping the self-intersection test makes the gate fail rather than pass silently.
  CheckParams no_si;
  no_si.self_intersections = false;
  const GateResult skipped = apply_gate(check_mesh(test::icosphere(5, 2), no_si), GateParams::for_profile(Profile::kPrint));
  EXPECT_FALSE(skipped.passed);
  EXPECT_EQ(skipped.violations.at(0).rule, "self_intersections");
}

TEST(Gate, DocumentedDefaults) {
  const CheckParams c;
  EXPECT_TRUE(c.self_intersections);
  EXPECT_EQ(c.near_fold_deg, 0.1);
  EXPECT_EQ(c.near_contact_mm, 0.0);
  EXPECT_EQ(c.near_contact_rel, 1e-6);
  EXPECT_EQ(c.degenerate_radius_ratio, 1e-3);
  EXPECT_EQ(c.degenerate_area_mm2, 1e-10);
  EXPECT_EQ(c.tiny_shell_volume_mm3, 1.0);
  EXPECT_EQ(c.tiny_shell_fraction, 1e-3);
  EXPECT_EQ(c.radius_ratio_bins, 10);
  const GateParams f = GateParams::for_profile(Profile::kFem);
  EXPECT_EQ(f.min_radius_ratio, 0.1);
  EXPECT_EQ(f.min_radius_ratio_p5, 0.4);
  EXPECT_EQ(f.min_angle_deg, 5.0);
  EXPECT_TRUE(f.require_no_near_folds);
  EXPECT_TRUE(f.require_no_near_contacts);
  const GateParams p = GateParams::for_profile(Profile::kPrint);
  EXPECT_EQ(p.min_radius_ratio, 0.0);
  EXPECT_FALSE(p.require_no_near_folds);
}
