// Measures (area, volume, radius ratio, components) and topology() on analytic shapes and
// hand-built defects whose geometry is given in the comments.
#include "check/measures.h"
#include "check/topology.h"
#include "support/shapes.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>

using namespace ctmesh;
using namespace ctmesh::check;
using Eigen::Vector3d;

TEST(Measures, RadiusRatioAnchors) {
  // Equilateral: ρ = 1 exactly (up to rounding).
  EXPECT_NEAR(radius_ratio({0, 0, 0}, {1, 0, 0}, {0.5, std::sqrt(3.0) / 2, 0}), 1.0, 1e-12);
  // Right isosceles: ρ = 2(√2 − 1) = 0.8284.
  EXPECT_NEAR(radius_ratio({0, 0, 0}, {1, 0, 0}, {0, 1, 0}), 2 * (std::sqrt(2.0) - 1), 1e-12);
  // Collinear and coincident points: 0.
  EXPECT_EQ(radius_ratio({0, 0, 0}, {1, 0, 0}, {2, 0, 0}), 0.0);
  EXPECT_EQ(radius_ratio({0, 0, 0}, {0, 0, 0}, {0, 1, 0}), 0.0);
  EXPECT_EQ(radius_ratio({0, 0, 0}, {1, 0, 0}, {NAN, 0, 0}), 0.0);
  // A needle of height 1e-6 over a unit base: ρ ≈ 8K²/(s abc) = 8·(0.5e-6)²/(1·1·0.5·0.5) = 8e-12.
  const double needle = radius_ratio({0, 0, 0}, {1, 0, 0}, {0.5, 1e-6, 0});
  EXPECT_NEAR(needle, 8e-12, 1e-15);
  // Scale invariance.
  EXPECT_NEAR(radius_ratio({0, 0, 0}, {1e-4, 0, 0}, {0, 2e-4, 0}), radius_ratio({0, 0, 0}, {1e4, 0, 0}, {0, 2e4, 0}), 1e-12);
}

TEST(Measures, AreaAngleAndCube) {
  EXPECT_DOUBLE_EQ(triangle_area({0, 0, 0}, {2, 0, 0}, {0, 3, 0}), 3.0);
  EXPECT_NEAR(min_angle_deg({0, 0, 0}, {1, 0, 0}, {0, 1, 0}), 45.0, 1e-12);
  EXPECT_NEAR(min_angle_deg({0, 0, 0}, {1, 0, 0}, {0.5, std::sqrt(3.0) / 2, 0}), 60.0, 1e-9);
  EXPECT_EQ(min_angle_deg({0, 0, 0}, {0, 0, 0}, {0, 1, 0}), 0.0);
  const TriangleMesh c = test::cube(2.0, {5, -3, 1});
  EXPECT_NEAR(surface_area_mm2(c), 24.0, 1e-12);
  EXPECT_NEAR(signed_volume_mm3(c), 8.0, 1e-12);
  EXPECT_NEAR(signed_volume_mm3(test::flipped(c)), -8.0, 1e-12);
  const BoundingBox b = bounding_box(c);
  EXPECT_FALSE(b.empty);
  EXPECT_NEAR((b.extent_mm() - Vector3d(2, 2, 2)).norm(), 0.0, 1e-15);
  EXPECT_TRUE(bounding_box(TriangleMesh{}).empty);
}

TEST(Measures, IcosphereConvergesToSphere) {
  const double r = 10.0;
  const TriangleMesh s = test::icosphere(r, 16, {100, 200, -50});
  // Independent orientation check: every face normal points away from the centre.
  for (const auto& t : s.triangles) {
    const Vector3d a = s.vertices[t[0]], b = s.vertices[t[1]], c = s.vertices[t[2]];
    ASSERT_GT((b - a).cross(c - a).dot((a + b + c) / 3 - Vector3d(100, 200, -50)), 0.0);
  }
  EXPECT_EQ(s.triangles.size(), 20u * 16 * 16);
  EXPECT_EQ(s.vertices.size(), 10u * 16 * 16 + 2);
  // Inscribed polyhedron: slightly below the sphere, converging as h² (h ≈ 1.1 mm here).
  const double v = signed_volume_mm3(s), a = surface_area_mm2(s);
  EXPECT_LT(v, 4.0 / 3 * M_PI * r * r * r);
  EXPECT_NEAR(v / (4.0 / 3 * M_PI * r * r * r), 1.0, 5e-3);
  EXPECT_NEAR(a / (4 * M_PI * r * r), 1.0, 5e-3);
}

TEST(Measures, FaceComponents) {
  // Two cubes sharing only the corner (1,1,1): a shared vertex does not connect faces.
  TriangleMesh m = test::concat(test::cube(1.0), test::cube(1.0, {1, 1, 1}));
  const Components c0 = face_components(m);
  EXPECT_EQ(c0.count, 2);
  EXPECT_EQ(c0.face_component[0], 0);
  EXPECT_EQ(c0.face_component[12], 1);
  // An invalid face is a component of its own.
  m.triangles.push_back({0, 0, 1});
  EXPECT_EQ(face_components(m).count, 3);
}

TEST(Topology, ClosedShapesAndGenus) {
  for (int freq : {1, 3, 7}) {
    const TopologyReport r = topology(test::icosphere(5.0, freq));
    EXPECT_TRUE(r.closed());
    EXPECT_TRUE(r.manifold());
    EXPECT_TRUE(r.oriented());
    EXPECT_EQ(r.euler_characteristic, 2);
    ASSERT_EQ(r.components.count, 1);
    EXPECT_EQ(r.component_info[0].genus.value_or(-1), 0);
    EXPECT_EQ(r.edge_count, 30u * freq * freq);
    EXPECT_GT(r.component_info[0].signed_volume_mm3, 0.0);
  }
  const TopologyReport t = topology(test::torus(10, 3, 24, 12));
  EXPECT_TRUE(t.closed() && t.manifold() && t.oriented());
  EXPECT_EQ(t.euler_characteristic, 0);
  EXPECT_EQ(t.component_info.at(0).genus.value_or(-1), 1);
  EXPECT_GT(t.component_info[0].signed_volume_mm3, 0.0);
  // Two tori and a sphere: three components, χ = 0 + 0 + 2.
  TriangleMesh three = test::concat(test::torus(10, 3, 24, 12), test::torus(5, 1, 16, 8));
  three = test::concat(three, test::icosphere(1.0, 2, {40, 0, 0}));
  const TopologyReport r3 = topology(three);
  EXPECT_EQ(r3.components.count, 3);
  EXPECT_EQ(r3.euler_characteristic, 2);
  EXPECT_EQ(r3.component_info[2].genus.value_or(-1), 0);
}

TEST(Topology, HoleOfOneFaceAndOfAFan) {
  TriangleMesh s = test::icosphere(10.0, 4);
  const auto removed = s.triangles[17];
  s.triangles.erase(s.triangles.begin() + 17);
  TopologyReport r = topology(s);
  EXPECT_FALSE(r.closed());
  EXPECT_EQ(r.boundary_edges.count, 3u);
  ASSERT_EQ(r.holes.size(), 1u);
  EXPECT_EQ(r.holes[0].edges, 3);
  double perimeter = 0;
  for (int i = 0; i < 3; ++i) perimeter += (s.vertices[removed[i]] - s.vertices[removed[(i + 1) % 3]]).norm();
  EXPECT_NEAR(r.holes[0].perimeter_mm, perimeter, 1e-12);
  EXPECT_TRUE(r.manifold());
  EXPECT_TRUE(r.oriented());
  EXPECT_EQ(r.non_manifold_vertices.count, 0u);
  EXPECT_EQ(r.euler_characteristic, 1);  // a disk
  EXPECT_FALSE(r.component_info[0].genus.has_value());
  // Remove the whole fan of vertex 0 (valence 5): one hole of 5 edges, vertex 0 unreferenced.
  TriangleMesh f = test::icosphere(10.0, 4);
  std::vector<std::array<int, 3>> keep;
  for (const auto& t : f.triangles)
    if (t[0] != 0 && t[1] != 0 && t[2] != 0) keep.push_back(t);
  f.triangles = keep;
  r = topology(f);
  ASSERT_EQ(r.holes.size(), 1u);
  EXPECT_EQ(r.holes[0].edges, 5);
  EXPECT_EQ(r.unreferenced_vertices.count, 1u);
  EXPECT_EQ(r.unreferenced_vertices.examples.at(0).vertices[0], 0);
}

TEST(Topology, FlippedPatchIsInconsistentOnItsRim) {
  TriangleMesh s = test::icosphere(10.0, 4);
  // Flip the fan of vertex 0 (valence 5): its 5 rim edges disagree, the 5 spokes still agree.
  for (auto& t : s.triangles)
    if (t[0] == 0 || t[1] == 0 || t[2] == 0) std::swap(t[1], t[2]);
  const TopologyReport r = topology(s);
  EXPECT_EQ(r.inconsistent_edges.count, 5u);
  EXPECT_TRUE(r.closed());
  EXPECT_TRUE(r.manifold());
  EXPECT_FALSE(r.oriented());
  EXPECT_FALSE(r.component_info[0].genus.has_value());
}

TEST(Topology, DuplicateFaceIsOnlyADuplicate) {
  for (bool reversed : {false, true}) {
    TriangleMesh s = test::icosphere(10.0, 3);
    auto t = s.triangles[5];
    if (reversed) std::swap(t[1], t[2]);
    s.triangles.push_back(t);
    const TopologyReport r = topology(s);
    EXPECT_EQ(r.duplicate_faces.count, 1u);
    EXPECT_EQ(r.duplicate_faces.examples.at(0).faces[0], static_cast<int>(s.triangles.size()) - 1);
    EXPECT_EQ(r.duplicate_faces.examples.at(0).faces[1], 5);
    EXPECT_TRUE(r.closed() && r.manifold() && r.oriented());
    EXPECT_EQ(r.components.count, 1);
  }
}

TEST(Topology, BowTieVertex) {
  // Cubes [0,1]³ and [1,2]³ glued at the corner (1,1,1): cube B's vertex 0 is replaced by A's 7.
  TriangleMesh m = test::concat(test::cube(1.0), test::cube(1.0, {1, 1, 1}));
  for (auto& t : m.triangles)
    for (int& i : t)
      if (i == 8) i = 7;
  const TopologyReport r = topology(m);
  EXPECT_EQ(r.non_manifold_vertices.count, 1u);
  EXPECT_EQ(r.non_manifold_vertices.examples.at(0).vertices[0], 7);
  EXPECT_NEAR((r.non_manifold_vertices.examples[0].position_mm - Vector3d(1, 1, 1)).norm(), 0.0, 1e-15);
  EXPECT_EQ(r.non_manifold_edges.count, 0u);
  EXPECT_TRUE(r.closed() && r.oriented());
  EXPECT_FALSE(r.manifold());
  EXPECT_EQ(r.components.count, 2);
  EXPECT_EQ(r.unreferenced_vertices.count, 1u);  // B's original corner, now unused
}

TEST(Topology, FinOnOneEdge) {
  // A third triangle on the cube edge (0,0,0)–(1,0,0), apex (0.5,−1,0.5) outside.
  TriangleMesh m = test::cube(1.0);
  m.vertices.emplace_back(0.5, -1, 0.5);
  m.triangles.push_back({0, 1, 8});
  const TopologyReport r = topology(m);
  EXPECT_EQ(r.non_manifold_edges.count, 1u);
  EXPECT_EQ(r.non_manifold_edges.examples.at(0).vertices[0], 0);
  EXPECT_EQ(r.non_manifold_edges.examples.at(0).vertices[1], 1);
  EXPECT_EQ(r.boundary_edges.count, 2u);       // the fin's free edges
  EXPECT_EQ(r.non_manifold_vertices.count, 0u);
  EXPECT_EQ(r.components.count, 1);
}

TEST(Topology, InvalidIndicesDoNotCrash) {
  TriangleMesh m = test::cube(1.0);
  m.triangles.push_back({0, 1, 99});
  m.triangles.push_back({-1, 1, 2});
  m.triangles.push_back({3, 3, 2});
  const TopologyReport r = topology(m);
  EXPECT_EQ(r.out_of_range_faces.count, 2u);
  EXPECT_EQ(r.repeated_index_faces.count, 1u);
  EXPECT_EQ(r.boundary_edges.count, 0u);
  EXPECT_FALSE(r.closed());
  const nlohmann::json j = to_json(r);
  EXPECT_EQ(j["out_of_range_faces"]["count"], 2);
  EXPECT_EQ(j["components"].size(), 4u);
}

TEST(Topology, EmptyMesh) {
  const TopologyReport r = topology(TriangleMesh{});
  EXPECT_EQ(r.components.count, 0);
  EXPECT_EQ(r.euler_characteristic, 0);
  EXPECT_TRUE(r.holes.empty());
}
