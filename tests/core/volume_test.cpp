#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "core/errors.h"
#include "core/mesh.h"
#include "core/volume.h"

namespace ctmesh {
namespace {

TEST(Grid, UniformGeometryAndIndexing) {
  const Grid g = Grid::uniform(4, 3, 5, 0.352, 0.352, 1.0);
  EXPECT_EQ(g.voxel_count(), 60u);
  EXPECT_EQ(g.index(1, 2, 3), 1u + 4u * (2u + 3u * 3u));
  EXPECT_DOUBLE_EQ(g.grid_mm(2, 1, 4).x(), 0.704);
  EXPECT_DOUBLE_EQ(g.grid_mm(2, 1, 4).z(), 4.0);
  EXPECT_DOUBLE_EQ(g.mean_slice_step_mm(), 1.0);
  EXPECT_DOUBLE_EQ(g.slice_step_unevenness(), 0.0);
  EXPECT_NO_THROW(g.validate());
}

TEST(Grid, UnevenSlicesInterpolate) {
  Grid g = Grid::uniform(2, 2, 3, 1, 1, 1);
  g.slice_z_mm = {0.0, 1.0, 3.0};
  EXPECT_DOUBLE_EQ(g.slice_z_at(1.5), 2.0);
  EXPECT_DOUBLE_EQ(g.slice_z_at(-1.0), -1.0);
  EXPECT_DOUBLE_EQ(g.slice_z_at(3.0), 5.0);
  EXPECT_NEAR(g.slice_step_unevenness(), 1.0 / 3.0, 1e-12);  // steps 1 and 2, mean 1.5
}

TEST(Grid, ValidateRejectsBadFields) {
  Grid g = Grid::uniform(2, 2, 2, 1, 1, 1);
  g.spacing_x_mm = 0;
  EXPECT_THROW(g.validate(), InvalidInput);
  g = Grid::uniform(2, 2, 2, 1, 1, 1);
  g.slice_z_mm = {0.0, 0.0};
  EXPECT_THROW(g.validate(), InvalidInput);
  g = Grid::uniform(2, 2, 2, 1, 1, 1);
  g.axes(0, 2) = 0.3;  // sheared
  EXPECT_THROW(g.validate(), InvalidInput);
}

TEST(Volume, ValidateRejectsNaN) {
  Volume v;
  v.grid = Grid::uniform(2, 2, 1, 1, 1, 1);
  v.values = {0.f, 1.f, std::nanf(""), 2.f};
  v.source = "x.nrrd";
  try {
    v.validate();
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("x.nrrd"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("not finite"), std::string::npos);
  }
}

TEST(Mesh, PatientFrameRoundTripAndMirroredWinding) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  m.triangles = {{0, 1, 2}};
  Grid g = Grid::uniform(2, 2, 2, 1, 1, 1);
  g.origin_lps_mm = {10, 20, 30};
  g.axes = Eigen::Vector3d(1, -1, 1).asDiagonal();  // mirrored
  ASSERT_TRUE(g.mirrored());
  const TriangleMesh p = to_patient_frame(m, g);
  EXPECT_EQ(p.triangles[0], (std::array<int, 3>{0, 2, 1}));
  EXPECT_TRUE(p.vertices[2].isApprox(Eigen::Vector3d(10, 19, 30)));
  const TriangleMesh back = to_grid_frame(p, g);
  EXPECT_EQ(back.triangles[0], m.triangles[0]);
  EXPECT_TRUE(back.vertices[2].isApprox(m.vertices[2]));
}

TEST(Mesh, HalfedgeRoundTripAndNonManifoldRefused) {
  TriangleMesh tet;
  tet.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  tet.triangles = {{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}};
  const HalfedgeMesh he = to_halfedge(tet);
  EXPECT_EQ(he.n_faces(), 4u);
  const TriangleMesh back = to_triangle_mesh(he);
  EXPECT_EQ(back.triangles, tet.triangles);
  TriangleMesh fin = tet;
  fin.vertices.push_back({1, 1, 1});
  fin.triangles.push_back({0, 1, 4});  // third face on edge (0,1) with the same direction
  EXPECT_THROW(to_halfedge(fin), InvalidInput);
}

}  // namespace
}  // namespace ctmesh
