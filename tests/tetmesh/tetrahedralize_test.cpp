#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <map>

#include "check/measures.h"
#include "core/errors.h"
#include "support/shapes.h"
#include "tetmesh/second_order.h"
#include "tetmesh/tetrahedralize.h"

namespace ctmesh {
namespace {

using test::box;

// Geodesic icosphere with 20·4^levels faces (frequency 2^levels).
TriangleMesh icosphere(double r, int levels) { return test::icosphere(r, 1 << levels); }

TEST(TetParams, DefaultsAndValidation) {
  const tetmesh::TetParams p;
  EXPECT_DOUBLE_EQ(p.radius_edge_ratio, 1.414);
  EXPECT_DOUBLE_EQ(p.min_dihedral_deg, 0.0);
  EXPECT_DOUBLE_EQ(p.max_volume_mm3, 0.0);
  EXPECT_TRUE(p.preserve_surface);
  EXPECT_NO_THROW(p.validate());
  tetmesh::TetParams bad;
  bad.radius_edge_ratio = 0.5;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.max_volume_mm3 = -1;
  EXPECT_THROW(bad.validate(), InvalidParameter);
}

TEST(TetQuality, RegularTetrahedron) {
  TetMesh m;
  m.nodes = {{1, 1, 1}, {1, -1, -1}, {-1, 1, -1}, {-1, -1, 1}};
  m.tets = {{0, 1, 2, 3}};
  if (tet_signed_volume(m.nodes[0], m.nodes[1], m.nodes[2], m.nodes[3]) < 0) std::swap(m.tets[0][2], m.tets[0][3]);
  const auto q = tetmesh::tet_quality(m);
  EXPECT_NEAR(q.radius_edge_min, std::sqrt(6.0) / 4.0, 1e-12);  // R / edge of a regular tet
  EXPECT_NEAR(q.dihedral_min_deg, std::acos(1.0 / 3.0) * 180.0 / M_PI, 1e-9);
  EXPECT_NEAR(q.dihedral_max_deg, q.dihedral_min_deg, 1e-9);
  EXPECT_NEAR(q.volume_sum_mm3, 8.0 / 3.0, 1e-12);
  EXPECT_EQ(q.nonpositive_tets, 0u);
}

TEST(TetQuality, SliverBeyondIntGoesToTheLastBin) {
  // A TetGen sliver: the apex 1e-14 mm above the circumcentre of the base, circumradius ~2.5e13
  // edges, a ratio beyond int (its histogram bin once overflowed the conversion: UBSan on
  // TotalSegmentator).
  TetMesh m;
  m.nodes = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0.5, 0.5, 1e-14}};
  m.tets = {{0, 1, 2, 3}};
  ASSERT_GT(tet_signed_volume(m.nodes[0], m.nodes[1], m.nodes[2], m.nodes[3]), 0.0);
  const auto q = tetmesh::tet_quality(m);
  EXPECT_GT(q.radius_edge_max, 1e12);
  EXPECT_EQ(q.radius_edge_histogram.back(), 1u);
}

TEST(Tetrahedralize, CubePreservedBoundaryFillsExactVolume) {
  const TriangleMesh cube = box({0, 0, 0}, {10, 10, 10});
  const auto r = tetmesh::tetrahedralize(cube, {});
  EXPECT_EQ(r.report.quality.nonpositive_tets, 0u);
  EXPECT_NEAR(r.report.volume_relative_difference, 0.0, 1e-9);
  EXPECT_EQ(r.report.boundary_faces, 12u);  // -Y: the surface triangulation is kept exactly
  // Boundary faces are outward: they enclose the same signed volume as the input.
  TriangleMesh boundary{r.mesh.nodes, r.mesh.boundary_faces};
  EXPECT_NEAR(check::signed_volume_mm3(boundary), 1000.0, 1e-9);
}

TEST(Tetrahedralize, VolumeBoundRefinesWhenBoundaryMayBeSplit) {
  // With -Y TetGen may not split the 12 big boundary triangles, so refinement needs preserve_surface = false.
  const TriangleMesh cube = box({0, 0, 0}, {10, 10, 10});
  tetmesh::TetParams p;
  p.max_volume_mm3 = 5.0;
  p.preserve_surface = false;
  const auto r = tetmesh::tetrahedralize(cube, p);
  EXPECT_GT(r.mesh.tets.size(), 200u);  // 1000 mm^3 with tets <= 5 mm^3
  EXPECT_EQ(r.report.quality.nonpositive_tets, 0u);
  EXPECT_LE(r.report.quality.volume_max_mm3, 5.0 + 1e-9);
  EXPECT_NEAR(r.report.quality.volume_sum_mm3, 1000.0, 1e-9 * 1000.0);
  EXPECT_LE(r.report.quality.radius_edge_max, 1.414 + 1e-6);
  TriangleMesh boundary{r.mesh.nodes, r.mesh.boundary_faces};
  EXPECT_NEAR(check::signed_volume_mm3(boundary), 1000.0, 1e-9);
}

TEST(Tetrahedralize, IcosphereQualityAndVolume) {
  const TriangleMesh sphere = icosphere(10.0, 3);  // 1280 triangles
  const auto r = tetmesh::tetrahedralize(sphere, {});
  const auto& q = r.report.quality;
  EXPECT_EQ(q.nonpositive_tets, 0u);
  EXPECT_EQ(r.report.boundary_faces, sphere.triangles.size());
  EXPECT_NEAR(r.report.volume_relative_difference, 0.0, 1e-9);
  EXPECT_GT(q.dihedral_min_deg, 0.0);
  EXPECT_LT(q.dihedral_max_deg, 180.0);
  EXPECT_EQ(r.report.regions, 1u);
}

TEST(Tetrahedralize, TwoShellsGiveTwoRegions) {
  TriangleMesh two = box({0, 0, 0}, {5, 5, 5});
  const TriangleMesh other = box({10, 0, 0}, {15, 5, 5});
  const int offset = static_cast<int>(two.vertices.size());
  two.vertices.insert(two.vertices.end(), other.vertices.begin(), other.vertices.end());
  for (auto t : other.triangles) two.triangles.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  const auto r = tetmesh::tetrahedralize(two, {});
  EXPECT_EQ(r.report.regions, 2u);
  std::map<int, double> volume_by_region;
  for (std::size_t t = 0; t < r.mesh.tets.size(); ++t) {
    const auto& q = r.mesh.tets[t];
    volume_by_region[r.mesh.tet_region[t]] +=
        tet_signed_volume(r.mesh.nodes[q[0]], r.mesh.nodes[q[1]], r.mesh.nodes[q[2]], r.mesh.nodes[q[3]]);
  }
  ASSERT_EQ(volume_by_region.size(), 2u);
  for (const auto& [region, vol] : volume_by_region) EXPECT_NEAR(vol, 125.0, 1e-9) << "region " << region;
}

TEST(Tetrahedralize, CavityStaysEmpty) {
  // A 10 mm cube with a 4 mm cubic cavity (inward-oriented inner shell): TetGen fills both
  // regions; the cavity's tets must be dropped, leaving 1000 - 64 mm^3 in one region.
  const TriangleMesh hollow = test::concat(box({0, 0, 0}, {10, 10, 10}), test::flipped(box({3, 3, 3}, {7, 7, 7})));
  const auto r = tetmesh::tetrahedralize(hollow, {});
  EXPECT_EQ(r.report.cavity_regions_removed, 1u);
  EXPECT_EQ(r.report.regions, 1u);
  EXPECT_NEAR(r.report.quality.volume_sum_mm3, 936.0, 1e-9 * 936.0);
  EXPECT_NEAR(r.report.volume_relative_difference, 0.0, 1e-9);
  EXPECT_EQ(r.report.boundary_faces, 24u);  // both shells, preserved
  for (int region : r.mesh.tet_region) EXPECT_EQ(region, 1);
  for (const auto& t : r.mesh.tets) {  // no tet inside the cavity
    const Eigen::Vector3d c = 0.25 * (r.mesh.nodes[t[0]] + r.mesh.nodes[t[1]] + r.mesh.nodes[t[2]] + r.mesh.nodes[t[3]]);
    EXPECT_FALSE((c.array() > 3.0).all() && (c.array() < 7.0).all()) << c.transpose();
  }
  // Every node is used by a tet (the cavity's interior nodes were dropped with it).
  std::vector<char> used(r.mesh.nodes.size(), 0);
  for (const auto& t : r.mesh.tets)
    for (int v : t) used[static_cast<std::size_t>(v)] = 1;
  EXPECT_EQ(std::count(used.begin(), used.end(), 0), 0);
  TriangleMesh boundary{r.mesh.nodes, r.mesh.boundary_faces};
  EXPECT_NEAR(check::signed_volume_mm3(boundary), 936.0, 1e-9);
}

TEST(Tetrahedralize, SelfIntersectingSurfaceIsAClearError) {
  // Two boxes that overlap: their union surface intersects itself.
  TriangleMesh two = box({0, 0, 0}, {5, 5, 5});
  const TriangleMesh other = box({2, 2, 2}, {7, 7, 7});
  const int offset = static_cast<int>(two.vertices.size());
  two.vertices.insert(two.vertices.end(), other.vertices.begin(), other.vertices.end());
  for (auto t : other.triangles) two.triangles.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  try {
    tetmesh::tetrahedralize(two, {});
    FAIL() << "TetGen accepted a self-intersecting surface";
  } catch (const ExternalToolError& e) {
    // TetGen 1.5 either reports the intersection (code 3) or crashes; both must become this error.
    const std::string what = e.what();
    EXPECT_TRUE(what.find("intersects itself") != std::string::npos || what.find("crashed") != std::string::npos) << what;
  }
}

TEST(Tetrahedralize, EmptySurfaceIsRefused) {
  EXPECT_THROW(tetmesh::tetrahedralize(TriangleMesh{}, {}), InvalidInput);
}

}  // namespace
}  // namespace ctmesh

namespace ctmesh {
namespace {

TEST(SecondOrder, StraightSliverHasJacobianRatioOne) {
  // A TetGen sliver against a preserved boundary: 1 mm edges, volume ~1e-15 mm³. With its mid
  // nodes at the edge midpoints the quadratic element is the linear one, ratio 1 (a sum over all
  // ten shape functions once rounded this to −0.81 on such an element).
  TetMesh m;
  const double h = 1e-14;
  m.nodes = {{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {0.5, 0.5, h}};
  m.tets = {{0, 1, 2, 3}};
  const int e[6][2] = {{0, 1}, {1, 2}, {2, 0}, {0, 3}, {1, 3}, {2, 3}};
  std::array<int, 6> mids{};
  for (int k = 0; k < 6; ++k) {
    mids[static_cast<std::size_t>(k)] = static_cast<int>(m.nodes.size());
    m.nodes.push_back(0.5 * (m.nodes[static_cast<std::size_t>(e[k][0])] + m.nodes[static_cast<std::size_t>(e[k][1])]));
  }
  m.tet_mid_nodes = {mids};
  ASSERT_GT(tet_signed_volume(m.nodes[0], m.nodes[1], m.nodes[2], m.nodes[3]), 0.0);
  EXPECT_DOUBLE_EQ(tetmesh::quadratic_jacobian_ratio(m, 0), 1.0);
  // A mid node pushed off its edge by a tenth of the height bends the element, still valid.
  m.nodes[static_cast<std::size_t>(mids[3])].z() += 0.1 * h;
  const double bent = tetmesh::quadratic_jacobian_ratio(m, 0);
  EXPECT_GT(bent, 0.0);
  EXPECT_LT(bent, 1.0 + 1e-6);
}

TEST(SecondOrder, CurvedBoundaryNodesLieOnTheSphereAndJacobiansStayPositive) {
  const TriangleMesh sphere = icosphere(10.0, 2);  // 320 triangles, chord sag visible
  auto r = tetmesh::tetrahedralize(sphere, {});
  TetMesh& mesh = r.mesh;
  const std::size_t corners = mesh.nodes.size();
  const auto rep = tetmesh::make_second_order(mesh, {});
  EXPECT_EQ(mesh.tet_mid_nodes.size(), mesh.tets.size());
  EXPECT_EQ(rep.boundary_edges, sphere.triangles.size() * 3 / 2);
  EXPECT_GT(rep.curved, rep.boundary_edges * 9 / 10);
  EXPECT_GT(rep.min_jacobian_ratio, 0.0);
  // Straight mid-edge points of this radius-10 icosphere sit up to ~0.13 mm inside the sphere;
  // curved ones must be much closer to it.
  double worst_curved = 0, worst_straight = 0;
  for (std::size_t t = 0; t < mesh.tets.size(); ++t)
    for (std::size_t e = 0; e < 6; ++e) {
      const auto node = static_cast<std::size_t>(mesh.tet_mid_nodes[t][e]);
      ASSERT_GE(node, corners);
      const double radius = mesh.nodes[node].norm();
      if (radius > 9.5) worst_curved = std::max(worst_curved, std::abs(radius - 10.0));
    }
  TetMesh straight = r.mesh;
  straight.nodes.resize(corners);
  straight.tet_mid_nodes.clear();
  tetmesh::SecondOrderParams flat;
  flat.curve_boundary = false;
  tetmesh::make_second_order(straight, flat);
  for (std::size_t t = 0; t < straight.tets.size(); ++t)
    for (std::size_t e = 0; e < 6; ++e) {
      const double radius = straight.nodes[static_cast<std::size_t>(straight.tet_mid_nodes[t][e])].norm();
      if (radius > 9.5) worst_straight = std::max(worst_straight, std::abs(radius - 10.0));
    }
  EXPECT_GT(worst_straight, 0.1) << "straight";
  EXPECT_LT(worst_curved, worst_straight / 4) << "curved " << worst_curved;
}

}  // namespace
}  // namespace ctmesh
