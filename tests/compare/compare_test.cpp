// Tests of src/compare: exact point-to-triangle distances (every Voronoi region, BVH vs brute
// force), the sampling (density, determinism, area-uniformity), Hausdorff statistics on
// concentric spheres, measures, distances to a phantom truth (MC of a sphere phantom in the LPS
// frame), the table formats and the `ctmesh compare` command.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include "check/measures.h"
#include "compare/compare.h"
#include "core/errors.h"
#include "exporters/export.h"
#include "mc/marching_cubes.h"
#include "phantom/phantom.h"
#include "support/shapes.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

using compare::CompareParams;
using Vec = Eigen::Vector3d;

TriangleMesh one_triangle() {
  TriangleMesh m;
  m.vertices = {Vec(0, 0, 0), Vec(1, 0, 0), Vec(0, 1, 0)};
  m.triangles = {{0, 1, 2}};
  return m;
}

TEST(CompareParams, DefaultsMatchTheHeader) {
  const CompareParams p;
  EXPECT_DOUBLE_EQ(p.samples_per_mm2, 20.0);
  EXPECT_TRUE(p.include_vertices);
  EXPECT_EQ(p.seed, 1u);
  EXPECT_TRUE(p.symmetric);
  EXPECT_EQ(p.radius_ratio_bins, 20);
  EXPECT_NO_THROW(p.validate());
  CompareParams bad;
  bad.samples_per_mm2 = 0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.radius_ratio_bins = 0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
}

TEST(SurfaceDistance, ExactInEveryVoronoiRegion) {
  const compare::SurfaceDistance d(one_triangle());
  Vec q;
  EXPECT_NEAR(d.distance_mm(Vec(0.2, 0.2, 1.0), &q), 1.0, 1e-15);  // face interior
  EXPECT_NEAR((q - Vec(0.2, 0.2, 0)).norm(), 0.0, 1e-15);
  EXPECT_NEAR(d.distance_mm(Vec(-1, -1, 0.5)), std::sqrt(2.25), 1e-15);  // vertex a
  EXPECT_NEAR(d.distance_mm(Vec(2, 0, 0)), 1.0, 1e-15);                  // vertex b
  EXPECT_NEAR(d.distance_mm(Vec(0, 3, 0)), 2.0, 1e-15);                  // vertex c
  EXPECT_NEAR(d.distance_mm(Vec(0.5, -1, 0)), 1.0, 1e-15);               // edge ab
  EXPECT_NEAR(d.distance_mm(Vec(-2, 0.5, 0)), 2.0, 1e-15);               // edge ca
  EXPECT_NEAR(d.distance_mm(Vec(1, 1, 0), &q), std::sqrt(0.5), 1e-15);   // edge bc
  EXPECT_NEAR((q - Vec(0.5, 0.5, 0)).norm(), 0.0, 1e-15);
  // A collinear (degenerate) triangle: the distance to its longest side.
  TriangleMesh line;
  line.vertices = {Vec(0, 0, 0), Vec(1, 0, 0), Vec(2, 0, 0)};
  line.triangles = {{0, 1, 2}};
  EXPECT_NEAR(compare::SurfaceDistance(line).distance_mm(Vec(1.5, 1, 0)), 1.0, 1e-15);
  // Two vertices at the same position (a collapsed side, as STL welding leaves after smoothing
  // shrank a tiny shell): finite, exact distances in every region.
  TriangleMesh collapsed;
  collapsed.vertices = {Vec(0, 0, 0), Vec(0, 0, 0), Vec(0, 2, 0)};
  collapsed.triangles = {{0, 1, 2}};
  const compare::SurfaceDistance cd(collapsed);
  for (const Vec& p : {Vec(-1, -1, 0), Vec(1, 1, 0), Vec(0, 3, 0), Vec(0.5, -0.5, 2)}) {
    const double d = cd.distance_mm(p);
    ASSERT_TRUE(std::isfinite(d)) << p.transpose();
    EXPECT_NEAR(d, (p - Vec(0, std::clamp(p.y(), 0.0, 2.0), 0)).norm(), 1e-15) << p.transpose();
  }
}

TEST(SurfaceDistance, TreeEqualsBruteForce) {
  const TriangleMesh m = test::concat(test::icosphere(5.0, 6), test::torus(12.0, 3.0, 24, 12));
  const compare::SurfaceDistance tree(m);
  const compare::SurfaceDistance single(one_triangle());
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-20, 20);
  std::vector<Vec> pts;
  for (int k = 0; k < 400; ++k) pts.push_back(Eigen::Vector3d{u(rng), u(rng), u(rng) * 0.5});
  const std::vector<double> fast = tree.distances_mm(pts);
  for (std::size_t k = 0; k < pts.size(); ++k) {
    double best = 1e300;
    for (const auto& t : m.triangles) {
      TriangleMesh one;
      one.vertices = {m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]]};
      one.triangles = {{0, 1, 2}};
      best = std::min(best, compare::SurfaceDistance(one).distance_mm(pts[k]));
    }
    EXPECT_NEAR(fast[k], best, 1e-12) << k;
    EXPECT_NEAR(tree.distance_mm(pts[k]), best, 1e-12) << k;
  }
  TriangleMesh none;
  none.vertices = {Vec(0, 0, 0)};
  none.triangles = {{0, 0, 7}};
  EXPECT_THROW(compare::SurfaceDistance{none}, InvalidInput);
}

TEST(Sampling, DensityDeterminismAndAreaUniformity) {
  // Two triangles of areas 0.5 and 4.5 mm².
  TriangleMesh m;
  m.vertices = {Vec(0, 0, 0), Vec(1, 0, 0), Vec(0, 1, 0), Vec(10, 0, 0), Vec(13, 0, 0), Vec(10, 3, 0)};
  m.triangles = {{0, 1, 2}, {3, 4, 5}};
  CompareParams p;
  p.samples_per_mm2 = 1000.3;  // fractional part exercised
  const auto s = compare::sample_surface(m, p);
  ASSERT_EQ(s.vertex_samples, 6u);
  ASSERT_EQ(s.points.size(), s.area_samples + 6);
  std::size_t small = 0;
  for (std::size_t k = 0; k < s.area_samples; ++k) {
    const Vec& x = s.points[k];
    EXPECT_EQ(x.z(), 0.0);
    if (s.faces[k] == 0) {
      ++small;
      EXPECT_TRUE(x.x() >= 0 && x.y() >= 0 && x.x() + x.y() <= 1 + 1e-12);
    } else {
      EXPECT_TRUE(x.x() >= 10 && x.y() >= 0 && (x.x() - 10) + x.y() <= 3 + 1e-12);
    }
  }
  EXPECT_NEAR(static_cast<double>(small), 500.15, 1.0);
  EXPECT_NEAR(static_cast<double>(s.area_samples - small), 4501.35, 1.0);
  // Area-uniform inside a triangle: the share in the half-area sub-triangle near vertex 3
  // (x - 10 + y <= 3 / sqrt 2) is 1/2 within 4 standard deviations.
  std::size_t near = 0, big = 0;
  for (std::size_t k = 0; k < s.area_samples; ++k)
    if (s.faces[k] == 1) {
      ++big;
      if ((s.points[k].x() - 10) + s.points[k].y() <= 3 / std::sqrt(2.0)) ++near;
    }
  EXPECT_NEAR(static_cast<double>(near) / big, 0.5, 4 * 0.5 / std::sqrt(static_cast<double>(big)));
  // Same seed, same samples; another seed, other samples.
  EXPECT_EQ(compare::sample_surface(m, p).points, s.points);
  CompareParams q = p;
  q.seed = 2;
  EXPECT_NE(compare::sample_surface(m, q).points, s.points);
  // Guard.
  q.max_samples = 100;
  EXPECT_THROW(compare::sample_surface(m, q), InvalidParameter);
}

TEST(Hausdorff, ConcentricSpheresAndIdenticalMeshes) {
  const TriangleMesh r10 = test::icosphere(10.0, 40);
  const TriangleMesh r105 = test::icosphere(10.5, 30);
  const compare::NamedMesh ref{"r10", &r10};
  const auto rep = compare::compare_meshes({{"r10.5", &r105}, {"same", &r10}}, &ref, nullptr, {});
  ASSERT_EQ(rep.rows.size(), 3u);
  EXPECT_TRUE(rep.rows[0].is_reference);
  EXPECT_FALSE(rep.rows[0].to_reference.has_value());
  const auto& out = rep.rows[1];
  ASSERT_TRUE(out.to_reference && out.from_reference && out.symmetric_mm);
  // Chords lie inside their sphere by at most the sagitta (< 0.01 mm at these resolutions).
  EXPECT_NEAR(out.to_reference->mean_mm, 0.5, 0.01);
  EXPECT_NEAR(out.to_reference->rms_mm, 0.5, 0.01);
  EXPECT_NEAR(out.to_reference->max_mm, 0.5, 0.01);
  EXPECT_NEAR(out.from_reference->mean_mm, 0.5, 0.01);
  EXPECT_NEAR(*out.symmetric_mm, std::max(out.to_reference->max_mm, out.from_reference->max_mm), 0);
  EXPECT_NEAR(static_cast<double>(out.to_reference->area_samples), check::surface_area_mm2(r105) * 20.0,
              4 * std::sqrt(static_cast<double>(r105.triangles.size())));
  EXPECT_EQ(out.to_reference->vertex_samples, r105.vertices.size());
  const auto& same = rep.rows[2];
  EXPECT_LT(same.to_reference->max_mm, 1e-12);
  EXPECT_LT(*same.symmetric_mm, 1e-12);
  EXPECT_THROW(compare::compare_meshes({{"x", &r10}}, nullptr, nullptr, {}), InvalidParameter);
}

TEST(Summary, MeasuresOfCubeAndTorus) {
  const auto c = compare::summarize_mesh(test::cube(2.0, Vec(1, 2, 3)));
  EXPECT_EQ(c.vertices, 8u);
  EXPECT_EQ(c.faces, 12u);
  EXPECT_EQ(c.euler_characteristic, 2);
  EXPECT_EQ(c.components, 1);
  ASSERT_TRUE(c.genus.has_value());
  EXPECT_EQ(*c.genus, 0);
  EXPECT_TRUE(c.closed && c.manifold && c.oriented);
  EXPECT_NEAR(c.area_mm2, 24.0, 1e-12);
  EXPECT_NEAR(c.volume_mm3, 8.0, 1e-12);
  EXPECT_NEAR((c.bbox.extent_mm() - Vec(2, 2, 2)).norm(), 0.0, 1e-12);
  EXPECT_EQ(c.quality.radius_ratio_histogram.size(), 20u);
  EXPECT_NEAR(c.quality.radius_ratio_mean, 2 * (std::sqrt(2.0) - 1), 1e-9);  // right isosceles
  const auto t = compare::summarize_mesh(test::torus(10, 3, 32, 16));
  ASSERT_TRUE(t.genus.has_value());
  EXPECT_EQ(*t.genus, 1);
  TriangleMesh open = test::cube(1.0);
  open.triangles.pop_back();
  EXPECT_FALSE(compare::summarize_mesh(open).genus.has_value());
}

TEST(Truth, SphereMeshAgainstAnalyticSphere) {
  const phantom::Shape sphere = phantom::Shape::sphere(10.0);
  const auto in = compare::distance_to_truth(test::icosphere(10.0, 40), sphere);
  EXPECT_LT(in.mean_mm, 0.01);
  EXPECT_LT(in.mean_signed_mm, 0.0) << "chords lie inside the sphere";
  EXPECT_LT(in.max_mm, 0.02);
  EXPECT_LT(in.normal_rms_deg, 1.0);
  const auto out = compare::distance_to_truth(test::icosphere(10.2, 40), sphere);
  EXPECT_NEAR(out.mean_signed_mm, 0.2, 0.01);
  EXPECT_NEAR(out.rms_mm, 0.2, 0.01);
  // An inward-facing (flipped) mesh has normals 180° off.
  const auto flipped = compare::distance_to_truth(test::flipped(test::icosphere(10.0, 20)), sphere);
  EXPECT_GT(flipped.normal_rms_deg, 170.0);
}

TEST(Truth, MarchingCubesOfASpherePhantomIsCloseToItsTruthInLps) {
  phantom::PhantomParams pp;
  pp.shape = phantom::ShapeKind::sphere;
  pp.dims.radius_mm = 8.0;
  pp.spacing_mm = {0.5, 0.5, 0.5};
  pp.noise_hu = 0.0;
  pp.center_lps_mm = Vec(20.0, -35.0, 110.0);  // far from the origin: a frame error shows
  const phantom::PhantomResult ph = phantom::make_phantom(pp);
  mc::McParams mp;
  mp.threshold = 0.5 * (pp.bone_hu + pp.tissue_hu);
  const mc::McResult r = mc::marching_cubes(ph.volume, mp);
  const TriangleMesh lps = to_patient_frame(r.mesh, ph.volume.grid);
  const auto t = compare::distance_to_truth(lps, ph.truth);
  EXPECT_LT(t.mean_mm, 0.05) << "half a voxel is 0.25 mm";
  EXPECT_LT(t.max_mm, 0.25);
  EXPECT_LT(t.normal_rms_deg, 10.0);
  // The grid-frame mesh (not mapped to LPS) is far off: the test sees frame mistakes.
  if ((ph.volume.grid.to_lps(Vec::Zero()) - Vec::Zero()).norm() > 1.0) {
    const auto g = compare::distance_to_truth(r.mesh, ph.truth);
    EXPECT_GT(g.mean_mm, 1.0);
  }
}

TEST(Format, MarkdownAndCsvHaveOneRowPerMesh) {
  const TriangleMesh a = test::icosphere(10.0, 12), b = test::icosphere(9.8, 10);
  const phantom::Shape sphere = phantom::Shape::sphere(10.0);
  const compare::NamedMesh ref{"mc", &a};
  const auto rep = compare::compare_meshes({{"ours", &b}}, &ref, &sphere, {});
  const std::string md = compare::format_markdown(rep);
  for (const char* s : {"Table 1", "Table 2", "Table 2b", "Table 3", "| mc (ref) |", "| ours |", "Sampling: 20"})
    EXPECT_NE(md.find(s), std::string::npos) << s << "\n" << md;
  const std::string csv = compare::format_csv(rep);
  std::istringstream in(csv);
  std::string line, header;
  std::getline(in, header);
  const auto commas = std::count(header.begin(), header.end(), ',');
  int rows = 0;
  while (std::getline(in, line)) {
    ++rows;
    EXPECT_EQ(std::count(line.begin(), line.end(), ','), commas) << line;
  }
  EXPECT_EQ(rows, 2);
  const nlohmann::json j = compare::to_json(rep);
  EXPECT_EQ(j["meshes"].size(), 2u);
  EXPECT_NEAR(j["meshes"][1]["to_truth"]["mean_signed_mm"].get<double>(), rep.rows[1].truth->mean_signed_mm, 0);
}


// ---- terrace index (issue #25) ----------------------------------------------------------------

// A closed tube along `axis` (unit) whose radius is linear between the given stations and
// kinked at them: r(z) at z = stations[k] is radii[k]. rows_per_segment rows of vertices per
// segment, nu around; fan caps at both ends.
TriangleMesh kinked_tube(const std::vector<double>& stations, const std::vector<double>& radii, int rows_per_segment,
                         int nu, const Eigen::Matrix3d& frame) {
  TriangleMesh m;
  std::vector<double> zs, rs;
  for (std::size_t k = 0; k + 1 < stations.size(); ++k)
    for (int r = 0; r < rows_per_segment; ++r) {
      const double t = static_cast<double>(r) / rows_per_segment;
      zs.push_back((1 - t) * stations[k] + t * stations[k + 1]);
      rs.push_back((1 - t) * radii[k] + t * radii[k + 1]);
    }
  zs.push_back(stations.back());
  rs.push_back(radii.back());
  const int rows = static_cast<int>(zs.size());
  for (int r = 0; r < rows; ++r)
    for (int u = 0; u < nu; ++u) {
      const double a = 2 * M_PI * u / nu;
      m.vertices.push_back(frame * Vec(rs[r] * std::cos(a), rs[r] * std::sin(a), zs[r]));
    }
  const int bottom = static_cast<int>(m.vertices.size());
  m.vertices.push_back(frame * Vec(0, 0, zs.front()));
  const int top = bottom + 1;
  m.vertices.push_back(frame * Vec(0, 0, zs.back()));
  for (int r = 0; r + 1 < rows; ++r)
    for (int u = 0; u < nu; ++u) {
      const int a = r * nu + u, b = r * nu + (u + 1) % nu, c = (r + 1) * nu + u, d = (r + 1) * nu + (u + 1) % nu;
      m.triangles.push_back({a, b, d});
      m.triangles.push_back({a, d, c});
    }
  for (int u = 0; u < nu; ++u) {
    m.triangles.push_back({bottom, (u + 1) % nu, u});
    m.triangles.push_back({top, (rows - 1) * nu + u, (rows - 1) * nu + (u + 1) % nu});
  }
  return m;
}

TEST(TerraceIndex, ParamsValidate) {
  const compare::TerraceParams p;
  EXPECT_DOUBLE_EQ(p.band_steps, 0.1);
  EXPECT_DOUBLE_EQ(p.reference_lo_steps, 0.2);
  EXPECT_DOUBLE_EQ(p.reference_hi_steps, 0.3);
  EXPECT_DOUBLE_EQ(p.exclude_normal_deg, 25.0);
  EXPECT_NO_THROW(p.validate());
  compare::TerraceParams bad;
  bad.band_steps = 0.3;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.reference_lo_steps = 0.35;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.exclude_normal_deg = 90;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  EXPECT_THROW(compare::terrace_index(test::icosphere(5, 8), Grid::uniform(4, 4, 1, 1, 1, 5)), InvalidInput);
}

TEST(TerraceIndex, SphereScoresAboutOne) {
  // A fine icosphere on a 5 mm slice grid at an arbitrary phase: no terraces anywhere.
  Grid g = Grid::uniform(10, 10, 12, 1, 1, 5);
  g.origin_lps_mm = Vec(0, 0, -28.3);
  const compare::TerraceStats s = compare::terrace_index(test::icosphere(20, 40), g);
  EXPECT_NEAR(s.index, 1.0, 0.05);
  EXPECT_NEAR(s.reference_mean_abs_h_per_mm, 0.05, 0.002);
  EXPECT_GT(s.excluded_normal, 0u);  // the poles
  EXPECT_EQ(s.excluded_boundary, 0u);
  EXPECT_GT(s.centre_vertices, 100u);
  EXPECT_GT(s.halfway_vertices, 100u);
}

TEST(TerraceIndex, RidgesAtSliceCentresOrHalfWayScoreHigh) {
  // Radius 10 / 11 mm alternating at z = 0, 5, 10, ...: kinks (ridges and grooves) on the
  // stations, straight frusta between them.
  std::vector<double> stations, radii;
  for (int k = -1; k <= 9; ++k) {
    stations.push_back(5.0 * k);
    radii.push_back(k % 2 ? 11.0 : 10.0);
  }
  const TriangleMesh tube = kinked_tube(stations, radii, 20, 96, Eigen::Matrix3d::Identity());
  // Slices on the stations: the kinks sit at the slice centres.
  Grid on = Grid::uniform(4, 4, 9, 1, 1, 5);
  const compare::TerraceStats c = compare::terrace_index(tube, on);
  EXPECT_GT(c.centre_ratio, 2.0);
  EXPECT_NEAR(c.halfway_ratio, 1.0, 0.1);
  EXPECT_DOUBLE_EQ(c.index, c.centre_ratio);
  EXPECT_GT(c.excluded_outside, 0u);  // the caps and the segments beyond the slices
  // Slices shifted by half a step: the same kinks now sit half-way.
  Grid off = on;
  off.origin_lps_mm = Vec(0, 0, 2.5);
  const compare::TerraceStats h = compare::terrace_index(tube, off);
  EXPECT_GT(h.halfway_ratio, 2.0);
  EXPECT_NEAR(h.centre_ratio, 1.0, 0.1);
  EXPECT_DOUBLE_EQ(h.index, h.halfway_ratio);
  // A straight cylinder on the same grid scores 1 exactly (every vertex has the same |H|).
  const TriangleMesh cyl = kinked_tube(stations, std::vector<double>(stations.size(), 10.0), 20, 96,
                                       Eigen::Matrix3d::Identity());
  EXPECT_NEAR(compare::terrace_index(cyl, on).index, 1.0, 1e-9);
  // A few spikes at slice centres (a sliver's cotangent blow-up) decide the plain mean, not
  // the clipped one.
  TriangleMesh spiky = cyl;
  const int nu = 96, rows_per_step = 20;
  for (int k = 1; k <= 4; ++k) {  // station k * 5 mm is row (k + 1) * rows_per_step (from -5 mm)
    // one spike at each of 4 slice centres: with their 1-rings 28 of ~15 000 used vertices
    Vec& p = spiky.vertices[static_cast<std::size_t>((k + 1) * rows_per_step * nu + 11 * k)];
    p.head<2>() *= 1.5;
  }
  compare::TerraceParams plain;
  plain.clip_quantile = 1.0;
  EXPECT_GT(compare::terrace_index(spiky, on, plain).centre_ratio, 1.1);
  EXPECT_NEAR(compare::terrace_index(spiky, on).centre_ratio, 1.0, 0.02);
}

TEST(TerraceIndex, FollowsTheSliceAxisAndUnevenSteps) {
  // The slice axis along LPS x (a sagittal stack) and uneven steps 3, 5, 4, 6, ... mm.
  Eigen::Matrix3d axes;
  axes << 0, 0, 1, 1, 0, 0, 0, 1, 0;  // i -> y, j -> z, k -> x
  std::vector<double> z = {0};
  const double steps[] = {3, 5, 4, 6, 3, 5, 4, 6};
  for (double s : steps) z.push_back(z.back() + s);
  std::vector<double> stations = {-4.0}, radii = {10.0};
  for (std::size_t k = 0; k < z.size(); ++k) {
    stations.push_back(z[k]);
    radii.push_back(k % 2 ? 11.0 : 10.0);
  }
  stations.push_back(z.back() + 4.0);
  radii.push_back(10.0);
  const TriangleMesh tube = kinked_tube(stations, radii, 20, 96, axes);
  Grid g = Grid::uniform(4, 4, static_cast<int>(z.size()), 1, 1, 1);
  g.slice_z_mm = z;
  g.axes = axes;
  const compare::TerraceStats s = compare::terrace_index(tube, g);
  EXPECT_GT(s.centre_ratio, 2.0);
  EXPECT_NEAR(s.halfway_ratio, 1.0, 0.15);
  // The same tube measured against a grid whose slice axis is LPS z sees no slice structure
  // along the tube (every vertex outside or at one phase band), so the frames matter.
  const Grid wrong = Grid::uniform(4, 4, static_cast<int>(z.size()), 1, 1, 1);
  EXPECT_FALSE(compare::terrace_index(tube, wrong).centre_ratio > 2.0);
}

TEST(CompareCommand, PhantomMcCompareAgainstTruth) {
  const auto dir = test::scratch_dir();
  const std::string exe = test::ctmesh_exe().string();
  std::string log;
  const auto vol = dir / "ph.nrrd", mc = dir / "mc.stl", rep = dir / "c.json", md = dir / "t.md";
  ASSERT_EQ(test::run_command(exe + " phantom --shape sphere --radius-mm 7 --spacing 0.5,0.5,0.5 --noise-hu 0 "
                                    "--center 10,-20,30 --quiet -o '" + vol.string() + "'",
                              &log),
            0)
      << log;
  ASSERT_EQ(test::run_command(exe + " mc '" + vol.string() + "' --threshold 620 --quiet -o '" + mc.string() + "'", &log), 0)
      << log;
  ASSERT_EQ(test::run_command(exe + " compare '" + mc.string() + "' --reference '" + mc.string() + "' --truth '" +
                                  (dir / "ph.json").string() + "' --samples-per-mm2 5 --quiet --report '" + rep.string() +
                                  "' -o '" + md.string() + "'",
                              &log),
            0)
      << log;
  std::ifstream f(rep);
  const nlohmann::json j = nlohmann::json::parse(f);
  ASSERT_EQ(j["meshes"].size(), 2u);
  EXPECT_LT(j["meshes"][1]["to_truth"]["mean_mm"].get<double>(), 0.05);
  EXPECT_LT(j["meshes"][1]["to_reference"]["max_mm"].get<double>(), 1e-6);
  EXPECT_DOUBLE_EQ(j["params"]["samples_per_mm2"].get<double>(), 5.0);
  std::ifstream t(md);
  std::stringstream ts;
  ts << t.rdbuf();
  EXPECT_NE(ts.str().find("Table 2b"), std::string::npos);
  // CSV on stdout.
  ASSERT_EQ(test::run_command(exe + " compare '" + mc.string() + "' --truth '" + (dir / "ph.json").string() +
                                  "' --samples-per-mm2 2 --csv",
                              &log),
            0)
      << log;
  EXPECT_EQ(log.rfind("mesh,is_reference", 0), 0u) << log;
  // The terrace index alone (no reference, no truth): one row, a number near 1 for a
  // sphere's MC at isotropic 0.5 mm, in the JSON report.
  const auto trep = dir / "terrace.json";
  ASSERT_EQ(test::run_command(exe + " compare '" + mc.string() + "' --terrace-volume '" + vol.string() +
                                  "' --quiet --report '" + trep.string() + "'",
                              &log),
            0)
      << log;
  {
    std::ifstream tf(trep);
    const nlohmann::json tj = nlohmann::json::parse(tf);
    ASSERT_EQ(tj["terrace"].size(), 1u);
    EXPECT_TRUE(tj["terrace"][0]["index"].is_number());
    EXPECT_GT(tj["terrace"][0]["used_vertices"].get<int>(), 100);
  }
  // Errors: missing truth, neither reference nor truth, bad density.
  EXPECT_EQ(test::run_command(exe + " compare '" + mc.string() + "' --truth '" + (dir / "nope.json").string() + "'", &log), 2)
      << log;
  EXPECT_EQ(test::run_command(exe + " compare '" + mc.string() + "'", &log), 2) << log;
  EXPECT_EQ(test::run_command(exe + " compare '" + mc.string() + "' --reference '" + mc.string() +
                                  "' --samples-per-mm2 -1",
                              &log),
            2)
      << log;
}

}  // namespace
}  // namespace ctmesh
