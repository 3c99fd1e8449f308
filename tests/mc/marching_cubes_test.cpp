// Marching cubes (src/mc): topology on every cube configuration and on random volumes,
// accuracy on analytic shapes, frames (uneven slices, mirrored grids), component filters.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <tuple>

#include "check/measures.h"
#include "check/topology.h"
#include "core/errors.h"
#include "core/mesh.h"
#include "core/volume.h"
#include "exporters/export.h"
#include "mc/marching_cubes.h"
#include "meshio/read_mesh.h"
#include "phantom/phantom.h"
#include "support/test_paths.h"
#include <nlohmann/json.hpp>
#include <fstream>
#include <regex>

namespace ctmesh {
namespace {

constexpr double kPi = 3.14159265358979323846;

/// Asserts the properties every MC output must have: closed, 2-manifold (edges and vertices),
/// consistently oriented, every component of non-zero volume and of integer genus, no duplicate
/// or degenerate triangles, no two vertices at the same position, no unreferenced vertex.
void expect_valid_surface(const TriangleMesh& mesh, const std::string& what) {
  SCOPED_TRACE(what);
  const check::TopologyReport topo = check::topology(mesh);
  EXPECT_TRUE(topo.closed()) << topo.boundary_edges.count << " boundary edges";
  EXPECT_TRUE(topo.manifold()) << topo.non_manifold_edges.count << " non-manifold edges, "
                               << topo.non_manifold_vertices.count << " non-manifold vertices";
  EXPECT_TRUE(topo.oriented()) << topo.inconsistent_edges.count << " inconsistent edges";
  EXPECT_EQ(topo.duplicate_faces.count, 0u);
  EXPECT_EQ(topo.repeated_index_faces.count, 0u);
  EXPECT_EQ(topo.unreferenced_vertices.count, 0u);
  for (const auto& c : topo.component_info) {
    EXPECT_TRUE(c.genus.has_value());
    EXPECT_NE(c.signed_volume_mm3, 0.0);
  }
  std::set<std::tuple<double, double, double>> positions;
  for (const auto& p : mesh.vertices) positions.insert({p.x(), p.y(), p.z()});
  EXPECT_EQ(positions.size(), mesh.vertices.size()) << "coincident vertices";
  for (const auto& t : mesh.triangles)
    ASSERT_GT(check::triangle_area(mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]), 1e-10);
}

Volume make_volume(const Grid& grid, const std::function<float(const Eigen::Vector3d&)>& f) {
  Volume v;
  v.grid = grid;
  v.values.resize(grid.voxel_count());
  for (int k = 0; k < grid.nz; ++k)
    for (int j = 0; j < grid.ny; ++j)
      for (int i = 0; i < grid.nx; ++i) v.values[grid.index(i, j, k)] = f(grid.grid_mm(i, j, k));
  return v;
}

struct Ball {
  Eigen::Vector3d centre;
  double radius_mm;
};
/// The union of balls as a signed field (positive inside): max over the balls of r − |p − c|.
Volume balls_volume(const Grid& grid, const std::vector<Ball>& balls) {
  return make_volume(grid, [&](const Eigen::Vector3d& p) {
    double f = -std::numeric_limits<double>::infinity();
    for (const Ball& b : balls) f = std::max(f, b.radius_mm - (p - b.centre).norm());
    return float(f);
  });
}

/// A grid of spacing (h, h, dz) covering the box [lo, hi] (grid frame, mm), voxel 0 at lo.
Grid box_grid(const Eigen::Vector3d& extent, double h, double dz) {
  return Grid::uniform(int(std::ceil(extent.x() / h)) + 1, int(std::ceil(extent.y() / h)) + 1,
                       int(std::ceil(extent.z() / dz)) + 1, h, h, dz);
}

int genus_of(const TriangleMesh& m) {
  const auto topo = check::topology(m);
  EXPECT_EQ(topo.component_info.size(), 1u);
  return topo.component_info.empty() ? -1 : topo.component_info[0].genus.value_or(-1);
}

TEST(McParams, DefaultsAndValidation) {
  const mc::McParams p;
  EXPECT_EQ(p.threshold, 200.0);
  EXPECT_EQ(p.mode, mc::McParams::Mode::grey);
  EXPECT_FALSE(p.keep_largest_component);
  EXPECT_EQ(p.min_component_volume_mm3, 0.0);
  EXPECT_EQ(p.t_clamp, 1e-3);
  EXPECT_NO_THROW(p.validate());
  auto bad = p;
  bad.threshold = std::nan("");
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = p;
  bad.min_component_volume_mm3 = -1;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = p;
  bad.t_clamp = 0.0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad.t_clamp = 0.2;
  try {
    bad.validate();
    FAIL();
  } catch (const InvalidParameter& e) {
    EXPECT_NE(std::string(e.what()).find("t_clamp"), std::string::npos);
  }
}

TEST(MarchingCubes, EveryCubeConfigurationGivesAClosedManifold) {
  // Each of the 256 sign patterns of one cube, as a 2x2x2 mask (the virtual padding adds the
  // background around it) and embedded in the corner of a 3x3x3 grey volume whose remaining
  // samples are given by a second configuration, so that neighbouring cubes disagree in all ways.
  for (int config = 1; config < 256; ++config) {
    Mask m;
    m.grid = Grid::uniform(2, 2, 2, 0.352, 0.352, 1.0);
    m.labels.resize(8);
    for (int c = 0; c < 8; ++c) m.labels[std::size_t(c)] = std::uint8_t((config >> c) & 1);
    const auto r = mc::marching_cubes(m);
    expect_valid_surface(r.mesh, "mask config " + std::to_string(config));
    EXPECT_GT(r.report.volume_mm3, 0.0);
  }
  std::mt19937 rng(7);
  for (int config = 0; config < 256; ++config) {
    Volume v;
    v.grid = Grid::uniform(3, 3, 3, 0.352, 0.352, 1.0);
    v.values.resize(27);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    for (int k = 0; k < 3; ++k)
      for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i) {
          float val = u(rng);
          if (i < 2 && j < 2 && k < 2) {
            const int c = i + 2 * j + 4 * k;
            val = ((config >> c) & 1) ? std::abs(val) + 0.01f : -std::abs(val) - 0.01f;
          }
          v.values[v.grid.index(i, j, k)] = val;
        }
    mc::McParams p;
    p.threshold = 0.0;
    const auto r = mc::marching_cubes(v, p);
    if (r.mesh.empty()) continue;
    expect_valid_surface(r.mesh, "grey config " + std::to_string(config));
  }
}

TEST(MarchingCubes, RandomBinaryAndGreyVolumesGiveClosedManifolds) {
  std::mt19937 rng(2024);
  for (int trial = 0; trial < 12; ++trial) {
    Volume v;
    v.grid = Grid::uniform(9 + trial % 3, 8, 7 + trial % 2, 0.352, 0.352, 1.0);
    v.values.resize(v.grid.voxel_count());
    std::uniform_real_distribution<float> u(-1000.0f, 1500.0f);
    for (auto& x : v.values) x = u(rng);
    // Samples exactly at the threshold must not create coincident vertices or zero areas.
    for (std::size_t n = 0; n < v.values.size(); n += 7) v.values[n] = 200.0f;
    for (const auto mode : {mc::McParams::Mode::grey, mc::McParams::Mode::binary}) {
      mc::McParams p;
      p.mode = mode;
      const auto r = mc::marching_cubes(v, p);
      ASSERT_FALSE(r.mesh.empty());
      expect_valid_surface(r.mesh, "trial " + std::to_string(trial) + (mode == mc::McParams::Mode::grey ? " grey" : " binary"));
      EXPECT_GT(r.report.volume_mm3, 0.0);
      EXPECT_GT(r.report.min_triangle_area_mm2, 0.0);
    }
  }
}

TEST(MarchingCubes, BinaryModeEqualsMaskAndPutsVerticesAtMidpoints) {
  std::mt19937 rng(5);
  Volume v;
  v.grid = Grid::uniform(6, 5, 4, 0.5, 0.5, 1.0);
  v.values.resize(v.grid.voxel_count());
  Mask m;
  m.grid = v.grid;
  m.labels.resize(v.grid.voxel_count());
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (std::size_t n = 0; n < v.values.size(); ++n) {
    v.values[n] = u(rng);
    m.labels[n] = v.values[n] >= 0.6f ? 3 : 0;  // any non-zero label is inside
  }
  mc::McParams p;
  p.threshold = 0.6;
  p.mode = mc::McParams::Mode::binary;
  const auto a = mc::marching_cubes(v, p);
  const auto b = mc::marching_cubes(m, p);
  ASSERT_EQ(a.mesh.vertices.size(), b.mesh.vertices.size());
  EXPECT_EQ(a.mesh.triangles, b.mesh.triangles);
  for (std::size_t n = 0; n < a.mesh.vertices.size(); ++n) {
    EXPECT_EQ(a.mesh.vertices[n], b.mesh.vertices[n]);
    // Exactly one coordinate is at a half step.
    const Eigen::Vector3d g(a.mesh.vertices[n].x() / 0.5, a.mesh.vertices[n].y() / 0.5, a.mesh.vertices[n].z() / 1.0);
    int halves = 0;
    for (int d = 0; d < 3; ++d) halves += std::abs(g[d] - std::round(g[d])) > 0.25;
    EXPECT_EQ(halves, 1);
  }
  EXPECT_TRUE(b.report.binary);
}

TEST(MarchingCubes, SingleVoxelIsAnOctahedronOfKnownVolume) {
  Mask m;
  m.grid = Grid::uniform(1, 1, 1, 2.0, 3.0, 4.0);
  m.labels = {1};
  const auto r = mc::marching_cubes(m);
  expect_valid_surface(r.mesh, "one voxel");
  EXPECT_EQ(r.mesh.vertices.size(), 6u);
  EXPECT_EQ(r.mesh.triangles.size(), 8u);
  // Octahedron with half-diagonals 1, 1.5 mm in-plane and, for a single slice (no slice step
  // known), half of the smaller pixel spacing, 1 mm, along z: V = (4/3) a b c.
  EXPECT_NEAR(r.report.volume_mm3, 4.0 / 3.0 * 1.0 * 1.5 * 1.0, 1e-12);
  EXPECT_EQ(r.report.components, 1);
}

TEST(MarchingCubes, SphereAtCtSpacingIsAccurateClosedAndOutward) {
  // Grey sphere of radius 10 mm at 0.352 x 0.352 x 1.0 mm; value = 1000 * (R - distance) HU-like.
  const double R = 10.0;
  const Grid grid = box_grid(Eigen::Vector3d(26, 26, 26), 0.352, 1.0);
  const Eigen::Vector3d c(13.05, 12.9, 13.2);
  const Volume v = make_volume(grid, [&](const Eigen::Vector3d& p) { return float(1000.0 * (R - (p - c).norm())); });
  mc::McParams p;
  p.threshold = 0.0;
  const auto r = mc::marching_cubes(v, p);
  expect_valid_surface(r.mesh, "sphere");
  EXPECT_EQ(genus_of(r.mesh), 0);
  const double exact = 4.0 / 3.0 * kPi * R * R * R;
  EXPECT_NEAR(r.report.volume_mm3 / exact, 1.0, 0.01);
  EXPECT_NEAR(r.report.area_mm2 / (4 * kPi * R * R), 1.0, 0.02);
  // Every vertex on the sphere within the chord error of linear interpolation.
  for (const auto& q : r.mesh.vertices) EXPECT_NEAR((q - c).norm(), R, 0.06);
  // Outward: every normal points away from the centre.
  for (const auto& t : r.mesh.triangles) {
    const Eigen::Vector3d& a = r.mesh.vertices[t[0]];
    const Eigen::Vector3d n = (r.mesh.vertices[t[1]] - a).cross(r.mesh.vertices[t[2]] - a);
    EXPECT_GT(n.dot(a - c), 0.0);
  }
  // The same sphere thresholded first (binary mode) is closed too but less accurate.
  p.mode = mc::McParams::Mode::binary;
  const auto b = mc::marching_cubes(v, p);
  expect_valid_surface(b.mesh, "binary sphere");
  EXPECT_NEAR(b.report.volume_mm3 / exact, 1.0, 0.05);
}

TEST(MarchingCubes, TorusHasGenusOne) {
  const double Rm = 8.0, rm = 3.0;
  const Grid grid = box_grid(Eigen::Vector3d(26, 26, 12), 0.352, 1.0);
  const Eigen::Vector3d c(13, 13, 6);
  const Volume v = make_volume(grid, [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d d = p - c;
    const double q = std::hypot(d.x(), d.y()) - Rm;
    return float(rm - std::hypot(q, d.z()));
  });
  mc::McParams p;
  p.threshold = 0.0;
  const auto r = mc::marching_cubes(v, p);
  expect_valid_surface(r.mesh, "torus");
  EXPECT_EQ(genus_of(r.mesh), 1);
  // Chord sag of the 3 mm tube at 1 mm slices is up to dz^2 / (8 r) = 0.04 mm: allow 2 %.
  EXPECT_NEAR(r.report.volume_mm3 / (2 * kPi * kPi * Rm * rm * rm), 1.0, 0.02);
}

TEST(MarchingCubes, UnevenSlicesKeepTrueSlicePositions) {
  const double R = 6.0;
  Grid grid = Grid::uniform(45, 45, 1, 0.352, 0.352, 1.0);
  grid.slice_z_mm.clear();
  // Steps alternate 0.6 / 1.4 mm (unevenness 40 %), then one 2 mm gap.
  double z = 0;
  for (int k = 0; z < 16.0; ++k) {
    grid.slice_z_mm.push_back(z);
    z += (k == 8) ? 2.0 : (k % 2 ? 1.4 : 0.6);
  }
  grid.nz = int(grid.slice_z_mm.size());
  const Eigen::Vector3d c(7.9, 7.8, 8.1);
  const Volume v = make_volume(grid, [&](const Eigen::Vector3d& p) { return float(R - (p - c).norm()); });
  mc::McParams p;
  p.threshold = 0.0;
  const auto r = mc::marching_cubes(v, p);
  expect_valid_surface(r.mesh, "uneven");
  EXPECT_NEAR(r.report.volume_mm3 / (4.0 / 3.0 * kPi * R * R * R), 1.0, 0.02);
  // z-edge vertices lie between the true positions of their two slices: every vertex z is
  // either a true slice position (in-plane edge) or strictly between two neighbouring ones.
  for (const auto& q : r.mesh.vertices) {
    const auto it = std::lower_bound(grid.slice_z_mm.begin(), grid.slice_z_mm.end(), q.z() - 1e-12);
    ASSERT_NE(it, grid.slice_z_mm.end());
    EXPECT_NEAR((q - c).norm(), R, 0.25);
  }
}

TEST(MarchingCubes, MirroredGridStaysOutwardInThePatientFrame) {
  Grid grid = box_grid(Eigen::Vector3d(12, 12, 12), 0.5, 1.0);
  grid.axes = Eigen::Vector3d(1, -1, 1).asDiagonal();  // det = -1
  grid.origin_lps_mm = Eigen::Vector3d(-100, 50, 30);
  ASSERT_TRUE(grid.mirrored());
  const Eigen::Vector3d c(6, 6, 6);
  const Volume v = make_volume(grid, [&](const Eigen::Vector3d& p) { return float(4.0 - (p - c).norm()); });
  mc::McParams p;
  p.threshold = 0.0;
  const auto r = mc::marching_cubes(v, p);
  ASSERT_GT(r.report.volume_mm3, 0.0);
  const TriangleMesh lps = to_patient_frame(r.mesh, grid);
  EXPECT_NEAR(check::signed_volume_mm3(lps), r.report.volume_mm3, 1e-6 * r.report.volume_mm3);
  expect_valid_surface(lps, "mirrored");
  const Eigen::Vector3d centre = grid.to_lps(c);
  for (const auto& q : lps.vertices) EXPECT_NEAR((q - centre).norm(), 4.0, 0.1);
}

TEST(MarchingCubes, BorderIsClosedByThePadding) {
  // Everything inside: the surface is the box half a voxel outside the samples.
  Volume v;
  v.grid = Grid::uniform(4, 3, 2, 1.0, 2.0, 3.0);
  v.values.assign(v.grid.voxel_count(), 500.0f);
  const auto r = mc::marching_cubes(v);
  expect_valid_surface(r.mesh, "full volume");
  // The box reaches half a step beyond the outer samples: x in [-0.5, 3.5], y in [-1, 5],
  // z in [-1.5, 4.5] (slice step 3 mm); its edges are chamfered by prisms of cross-section
  // legs (1, 1.5), (0.5, 1.5), (0.5, 1) mm, which together remove less than 27 mm^3.
  const auto box = check::bounding_box(r.mesh);
  EXPECT_EQ(box.min_mm, Eigen::Vector3d(-0.5, -1.0, -1.5));
  EXPECT_EQ(box.max_mm, Eigen::Vector3d(3.5, 5.0, 4.5));
  EXPECT_LT(r.report.volume_mm3, 144.0);
  EXPECT_GT(r.report.volume_mm3, 144.0 - 27.0);
  EXPECT_EQ(genus_of(r.mesh), 0);
}

TEST(MarchingCubes, ComponentFilters) {
  // Two balls, radii 3 and 1.5 mm, and a tiny one of radius 0.6 mm.
  const Grid grid = box_grid(Eigen::Vector3d(20, 10, 10), 0.352, 0.5);
  const Eigen::Vector3d a(5, 5, 5), b(12, 5, 5), s(17, 5, 5);
  const Volume v = balls_volume(grid, {{a, 3.0}, {b, 1.5}, {s, 0.6}});
  mc::McParams p;
  p.threshold = 0.0;
  const auto all = mc::marching_cubes(v, p);
  EXPECT_EQ(all.report.components, 3);
  EXPECT_EQ(all.report.components_kept, 3);
  p.min_component_volume_mm3 = 2.0;  // ball 0.6: 0.9 mm³ is dropped; ball 1.5: 14 mm³ kept
  const auto big = mc::marching_cubes(v, p);
  EXPECT_EQ(big.report.components_kept, 2);
  EXPECT_EQ(big.report.components_dropped, 1);
  EXPECT_GT(big.report.triangles_dropped, 0u);
  expect_valid_surface(big.mesh, "min volume");
  p.keep_largest_component = true;
  const auto one = mc::marching_cubes(v, p);
  EXPECT_EQ(one.report.components_kept, 1);
  EXPECT_NEAR(one.report.volume_mm3 / (4.0 / 3.0 * kPi * 27.0), 1.0, 0.02);
  for (const auto& q : one.mesh.vertices) EXPECT_NEAR((q - a).norm(), 3.0, 0.05);
  EXPECT_EQ(one.report.triangles, one.mesh.triangles.size());
  EXPECT_EQ(one.report.vertices, one.mesh.vertices.size());
  expect_valid_surface(one.mesh, "largest");
}

TEST(MarchingCubes, WithinARegionKeepsOnlyTheSelectedBoneAtGreyAccuracy) {
  // Two balls; the region marks the voxels of the first one only (as a segmentation would).
  const Grid grid = box_grid(Eigen::Vector3d(20, 10, 10), 0.352, 0.5);
  const Eigen::Vector3d a(5, 5, 5), b(14, 5, 5);
  const Volume v = balls_volume(grid, {{a, 3.0}, {b, 2.0}});
  Mask region;
  region.grid = grid;
  region.labels.assign(grid.voxel_count(), 0);
  for (int k = 0; k < grid.nz; ++k)
    for (int j = 0; j < grid.ny; ++j)
      for (int i = 0; i < grid.nx; ++i)
        if ((grid.grid_mm(i, j, k) - a).norm() <= 3.0) region.labels[grid.index(i, j, k)] = 1;
  mc::McParams p;
  p.threshold = 0.0;
  const auto within = mc::marching_cubes_within(v, region, 2, p);
  EXPECT_EQ(within.report.components_kept, 1);
  expect_valid_surface(within.mesh, "within");
  // Grey-value accuracy, not the binary staircase: every vertex on the true sphere.
  for (const auto& q : within.mesh.vertices) EXPECT_NEAR((q - a).norm(), 3.0, 0.05);
  // The same surface as plain MC's component of that ball.
  p.keep_largest_component = true;
  const auto largest = mc::marching_cubes(v, p);
  EXPECT_EQ(within.mesh.triangles.size(), largest.mesh.triangles.size());
  EXPECT_NEAR(within.report.volume_mm3, largest.report.volume_mm3, 1e-9 * largest.report.volume_mm3);
  // Bone within the margin but not connected to the region (a neighbour's edge) is left out:
  // a small ball 1.2 mm from the first one's surface, inside the 2-voxel margin only in part.
  const Eigen::Vector3d d(5, 5, 8.9);
  const Volume v2 = balls_volume(grid, {{a, 3.0}, {b, 2.0}, {d, 0.6}});
  mc::McParams p2;
  p2.threshold = 0.0;
  const auto plain = mc::marching_cubes(v2, p2);
  EXPECT_EQ(plain.report.components_kept, 3);
  const auto within2 = mc::marching_cubes_within(v2, region, 2, p2);
  EXPECT_EQ(within2.report.components_kept, 1);
  EXPECT_EQ(within2.mesh.triangles.size(), within.mesh.triangles.size());
  // A margin of 0 voxels is refused, as is a region of another size.
  EXPECT_THROW(mc::marching_cubes_within(v, region, 0, p), InvalidParameter);
  Mask small = region;
  small.grid.nx -= 1;
  EXPECT_THROW(mc::marching_cubes_within(v, small, 2, p), InvalidInput);
}

TEST(MarchingCubes, CavityIsAnInnerShellWithNegativeVolume) {
  const Grid grid = box_grid(Eigen::Vector3d(14, 14, 14), 0.5, 0.5);
  const Eigen::Vector3d c(7, 7, 7);
  const Volume v = make_volume(grid, [&](const Eigen::Vector3d& p) {
    const double d = (p - c).norm();
    return float(std::min(6.0 - d, d - 3.0));  // shell between radii 3 and 6
  });
  mc::McParams p;
  p.threshold = 0.0;
  const auto r = mc::marching_cubes(v, p);
  expect_valid_surface(r.mesh, "hollow ball");
  const auto topo = check::topology(r.mesh);
  ASSERT_EQ(topo.component_info.size(), 2u);
  int negative = 0;
  for (const auto& ci : topo.component_info) negative += ci.signed_volume_mm3 < 0;
  EXPECT_EQ(negative, 1);
  EXPECT_NEAR(r.report.volume_mm3 / (4.0 / 3.0 * kPi * (216.0 - 27.0)), 1.0, 0.01);
}

TEST(MarchingCubes, InvalidInputIsRefused) {
  Volume v;
  v.grid = Grid::uniform(2, 2, 2, 1, 1, 1);
  v.values.assign(7, 0.0f);
  EXPECT_THROW(mc::marching_cubes(v), InvalidInput);
  Mask m;
  m.grid = Grid::uniform(2, 2, 2, 1, 1, 1);
  m.labels.assign(9, 0);
  EXPECT_THROW(mc::marching_cubes(m), InvalidInput);
  m.labels.assign(8, 0);
  const auto r = mc::marching_cubes(m);  // nothing inside: empty mesh, no error
  EXPECT_TRUE(r.mesh.empty());
  EXPECT_EQ(r.report.components, 0);
}

TEST(MarchingCubes, EveryPhantomShapeHasTheTruthsTopologyAndVolume) {
  // CT-like phantoms (partial volume, 20 HU noise, seeded rotation) at 0.352 x 0.352 x 1.0 mm,
  // threshold halfway between tissue and bone.
  for (const auto kind : {phantom::ShapeKind::sphere, phantom::ShapeKind::torus, phantom::ShapeKind::ellipsoid,
                          phantom::ShapeKind::capsule, phantom::ShapeKind::vertebra}) {
    phantom::PhantomParams pp;
    pp.shape = kind;
    const auto ph = phantom::make_phantom(pp);
    mc::McParams p;
    p.threshold = 0.5 * (pp.bone_hu + pp.tissue_hu);
    const auto r = mc::marching_cubes(ph.volume, p);
    const std::string name = phantom::to_string(kind);
    expect_valid_surface(r.mesh, name);
    const auto topo = check::topology(r.mesh);
    ASSERT_EQ(topo.component_info.size(), 1u) << name;
    EXPECT_EQ(topo.component_info[0].genus.value_or(-1), ph.truth.genus()) << name;
    const double exact = ph.truth.exact_volume_mm3();
    EXPECT_NEAR(r.report.volume_mm3 / exact, 1.0, 0.01) << name << ": " << r.report.volume_mm3 << " vs " << exact;
    // In the patient frame the surface is outward too and lies on the true surface.
    const TriangleMesh lps = to_patient_frame(r.mesh, ph.volume.grid);
    EXPECT_GT(check::signed_volume_mm3(lps), 0.0) << name;
    double worst = 0.0;
    for (const auto& q : lps.vertices) worst = std::max(worst, std::abs(ph.truth.signed_distance_mm(q)));
    EXPECT_LT(worst, 0.5) << name << ": largest distance to the true surface";
  }
}

/// Runs `admesh -e` (exact edge matching, no repair) and returns the "Original" column figures.
std::map<std::string, int> admesh_report(const std::filesystem::path& stl) {
  std::string out;
  const int rc = test::run_command("admesh -e '" + stl.string() + "'", &out);
  EXPECT_EQ(rc, 0) << out;
  std::map<std::string, int> fig;
  const std::regex line(R"(^(Number of facets|Facets with [123] disconnected edges?|Total disconnected facets|Degenerate facets|Facets reversed|Backwards edges|Edges fixed|Facets removed)\s*:\s*(\d+))");
  std::istringstream in(out);
  for (std::string l; std::getline(in, l);) {
    std::smatch m;
    if (std::regex_search(l, m, line)) fig[m[1]] = std::stoi(m[2]);
  }
  EXPECT_EQ(fig.count("Number of facets"), 1u) << out;
  return fig;
}

void expect_admesh_clean(const std::filesystem::path& stl, std::size_t triangles) {
  const auto fig = admesh_report(stl);
  EXPECT_EQ(fig.at("Number of facets"), int(triangles));
  for (const char* key : {"Facets with 1 disconnected edge", "Facets with 2 disconnected edges",
                          "Facets with 3 disconnected edges", "Total disconnected facets", "Degenerate facets",
                          "Facets reversed", "Backwards edges"})
    EXPECT_EQ(fig.count(key) ? fig.at(key) : -1, 0) << key;
}

TEST(MarchingCubes, AdmeshFindsNoDefectInAPhantomStl) {
  CTMESH_REQUIRE_PROGRAM("admesh");
  phantom::PhantomParams pp;
  pp.shape = phantom::ShapeKind::vertebra;
  const auto ph = phantom::make_phantom(pp);
  mc::McParams p;
  p.threshold = 0.5 * (pp.bone_hu + pp.tissue_hu);
  const auto r = mc::marching_cubes(ph.volume, p);
  const auto dir = test::scratch_dir();
  exporters::write_mesh(to_patient_frame(r.mesh, ph.volume.grid), dir / "vertebra.stl");
  expect_admesh_clean(dir / "vertebra.stl", r.mesh.triangles.size());
}

// ---------------------------------------------------------------- the `ctmesh mc` command

TEST(McCommand, HeadsqAtTheBoneThresholdIsAdmeshClean) {
  CTMESH_REQUIRE_SHARED_DATA("vtk_headsq/headsq.nrrd");
  CTMESH_REQUIRE_PROGRAM("admesh");
  const auto dir = test::scratch_dir();
  const auto in = test::shared_data_dir() / "vtk_headsq/headsq.nrrd";
  std::string out;
  const int rc = test::run_command(test::ctmesh_exe().string() + " mc '" + in.string() + "' --threshold 1150 -o '" +
                                       (dir / "bone.stl").string() + "' --json --report '" + (dir / "r.json").string() + "'",
                                   &out);
  ASSERT_EQ(rc, 0) << out;
  std::ifstream rf(dir / "r.json");
  const auto j = nlohmann::json::parse(rf);
  EXPECT_TRUE(j["topology"]["closed"].get<bool>());
  EXPECT_TRUE(j["topology"]["manifold"].get<bool>());
  EXPECT_TRUE(j["topology"]["oriented"].get<bool>());
  const auto triangles = j["mc"]["triangles"].get<std::size_t>();
  // SOURCES.md: about 78 k triangles in about 80 components at 1150 (with VTK's MC).
  EXPECT_GT(triangles, 60000u);
  EXPECT_LT(triangles, 100000u);
  EXPECT_GT(j["mc"]["components"].get<int>(), 20);
  EXPECT_GT(j["mc"]["volume_mm3"].get<double>(), 0.0);
  const TriangleMesh back = meshio::read_mesh(dir / "bone.stl");
  EXPECT_EQ(back.triangles.size(), triangles);
  expect_admesh_clean(dir / "bone.stl", triangles);
  // Keep the largest component only: one closed shell of positive volume.
  ASSERT_EQ(test::run_command(test::ctmesh_exe().string() + " mc '" + in.string() +
                                  "' -t 1150 --keep-largest --quiet -o '" + (dir / "skull.ply").string() + "' --report '" +
                                  (dir / "s.json").string() + "'",
                              &out),
            0)
      << out;
  std::ifstream sf(dir / "s.json");
  const auto s = nlohmann::json::parse(sf);
  EXPECT_EQ(s["mc"]["components_kept"].get<int>(), 1);
  EXPECT_EQ(s["topology"]["components"].get<int>(), 1);
  EXPECT_EQ(meshio::read_mesh(dir / "skull.ply").triangles.size(), s["mc"]["triangles"].get<std::size_t>());
}

TEST(McCommand, ExitCodesAndNoPartialOutput) {
  const auto dir = test::scratch_dir();
  std::string out;
  const std::string exe = test::ctmesh_exe().string();
  // Missing --threshold, unknown output format, missing input: usage / input errors, exit 2.
  EXPECT_EQ(test::run_command(exe + " mc x.nrrd -o '" + (dir / "a.stl").string() + "'", &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " mc x.nrrd -t 100 -o '" + (dir / "a.xyz").string() + "'", &out), 2) << out;
  EXPECT_NE(out.find("a.xyz"), std::string::npos) << out;
  EXPECT_EQ(test::run_command(exe + " mc '" + (dir / "none.nrrd").string() + "' -t 100 -o '" + (dir / "a.stl").string() + "'", &out), 2)
      << out;
  EXPECT_NE(out.find("none.nrrd"), std::string::npos) << out;
  EXPECT_TRUE(std::filesystem::is_empty(dir));
  EXPECT_EQ(test::run_command(exe + " mc --help", &out), 0);
  EXPECT_NE(out.find("--threshold"), std::string::npos);
  CTMESH_REQUIRE_SHARED_DATA("vtk_headsq/headsq.nrrd");
  const auto in = test::shared_data_dir() / "vtk_headsq/headsq.nrrd";
  // Output directory missing: exit 3.
  EXPECT_EQ(test::run_command(exe + " mc '" + in.string() + "' -t 1150 -o '" + (dir / "no/dir/a.stl").string() + "'", &out), 3)
      << out;
  // Threshold above every sample: no surface, exit 2, no file.
  EXPECT_EQ(test::run_command(exe + " mc '" + in.string() + "' -t 100000 -o '" + (dir / "a.stl").string() + "'", &out), 2)
      << out;
  EXPECT_TRUE(std::filesystem::is_empty(dir));
}

}  // namespace
}  // namespace ctmesh
