// Mean curvature on shapes with known H: sphere 1/r, cylinder 1/(2r), plane 0, and the sign.
#include "curvature/curvature.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>

#include "core/errors.h"
#include "support/shapes.h"

namespace ctmesh::curvature {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Open tube of radius r around z, z in [0, height], nu × nv quads split along alternating diagonals.
TriangleMesh tube(double r, double height, int nu, int nv) {
  TriangleMesh m;
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const double a = 2.0 * kPi * i / nu;
      m.vertices.emplace_back(r * std::cos(a), r * std::sin(a), height * j / nv);
    }
  auto id = [&](int i, int j) { return j * nu + (i % nu); };
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      // Counter-clockwise seen from outside (+radial): (i,j) → (i+1,j) → (i+1,j+1).
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return m;
}

// Unit grid in the z = 0 plane with jittered interior vertices (seeded), normal +z.
TriangleMesh jittered_plane(int n, double step_mm) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.3 * step_mm, 0.3 * step_mm);
  TriangleMesh m;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const bool inner = i > 0 && j > 0 && i < n && j < n;
      m.vertices.push_back(Eigen::Vector3d{i * step_mm + (inner ? jitter(rng) : 0.0), j * step_mm + (inner ? jitter(rng) : 0.0), 0.0});
    }
  auto id = [&](int i, int j) { return j * (n + 1) + i; };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return m;
}

TEST(CurvatureParams, DefaultsAndValidate) {
  CurvatureParams p;
  EXPECT_DOUBLE_EQ(p.clamp_percentile, 0.02);
  EXPECT_NO_THROW(p.validate());
  p.clamp_percentile = 0.5;
  EXPECT_THROW(p.validate(), InvalidParameter);
  p.clamp_percentile = -0.1;
  EXPECT_THROW(p.validate(), InvalidParameter);
  EXPECT_THROW(mean_curvature(test::cube(1.0), p), InvalidParameter);
}

TEST(MeanCurvature, SphereIsOneOverRadius) {
  for (double r : {1.0, 12.5}) {
    const TriangleMesh m = test::icosphere(r, 16, Eigen::Vector3d(3, -2, 40));
    const CurvatureResult res = mean_curvature(m);
    ASSERT_EQ(res.mean_curvature_per_mm.size(), m.vertices.size());
    for (double h : res.mean_curvature_per_mm) EXPECT_NEAR(h * r, 1.0, 0.015);
    EXPECT_EQ(res.report.boundary_vertices, 0u);
    EXPECT_NEAR(res.report.mean_per_mm * r, 1.0, 0.005);
    EXPECT_LE(res.report.min_per_mm, res.report.lo_per_mm);
    EXPECT_LE(res.report.lo_per_mm, res.report.hi_per_mm);
    EXPECT_LE(res.report.hi_per_mm, res.report.max_per_mm);
  }
}

TEST(MeanCurvature, InwardSphereIsNegative) {
  const double r = 5.0;
  const CurvatureResult res = mean_curvature(test::flipped(test::icosphere(r, 12)));
  for (double h : res.mean_curvature_per_mm) EXPECT_NEAR(h * r, -1.0, 0.015);
}

TEST(MeanCurvature, CylinderSideIsOneOverTwoRadius) {
  const double r = 4.0;
  const int nu = 96, nv = 40;
  // Quads of aspect ~1: height step equals the arc step.
  const TriangleMesh m = tube(r, nv * 2.0 * kPi * r / nu, nu, nv);
  const CurvatureResult res = mean_curvature(m);
  EXPECT_EQ(res.report.boundary_vertices, static_cast<std::size_t>(2 * nu));  // the two rims
  for (int j = 1; j < nv; ++j)
    for (int i = 0; i < nu; ++i) EXPECT_NEAR(res.mean_curvature_per_mm[j * nu + i] * 2.0 * r, 1.0, 0.01);
  for (int i = 0; i < nu; ++i) EXPECT_EQ(res.mean_curvature_per_mm[i], 0.0);  // rim vertices excluded
  // Inside-out tube: negative.
  const CurvatureResult inv = mean_curvature(test::flipped(m));
  EXPECT_NEAR(inv.mean_curvature_per_mm[5 * nu + 3] * 2.0 * r, -1.0, 0.01);
}

TEST(MeanCurvature, PlaneIsZero) {
  const int n = 12;
  const CurvatureResult res = mean_curvature(jittered_plane(n, 0.7));
  EXPECT_EQ(res.report.boundary_vertices, static_cast<std::size_t>(4 * n));
  for (double h : res.mean_curvature_per_mm) EXPECT_NEAR(h, 0.0, 1e-9);
}

TEST(MeanCurvature, ReportJsonAndPercentiles) {
  // Two spheres of radius 1 and 4: the 2 % clip keeps both ends inside [0.25, 1].
  const TriangleMesh m = test::concat(test::icosphere(1.0, 8), test::icosphere(4.0, 8, Eigen::Vector3d(20, 0, 0)));
  CurvatureParams p;
  p.clamp_percentile = 0.0;
  const CurvatureResult all = mean_curvature(m, p);
  EXPECT_DOUBLE_EQ(all.report.lo_per_mm, all.report.min_per_mm);
  EXPECT_DOUBLE_EQ(all.report.hi_per_mm, all.report.max_per_mm);
  EXPECT_NEAR(all.report.min_per_mm, 0.25, 0.01);
  EXPECT_NEAR(all.report.max_per_mm, 1.0, 0.02);
  EXPECT_NEAR(all.report.mean_per_mm, 0.625, 0.01);  // equal vertex counts
  const nlohmann::json j = to_json(all.report);
  EXPECT_DOUBLE_EQ(j.at("mean_per_mm").get<double>(), all.report.mean_per_mm);
  EXPECT_EQ(j.at("boundary_vertices").get<std::size_t>(), 0u);
}

TEST(ColourMap, DivergingIsWhiteAtZeroBlueNegativeRedPositive) {
  const auto c = colour_map({0.0, -1.0, 1.0, -5.0, 5.0, std::nan("")}, -0.5, 1.0, ColourMap::diverging);
  ASSERT_EQ(c.size(), 6u);
  for (float x : c[0]) EXPECT_FLOAT_EQ(x, 1.0f);
  EXPECT_GT(c[1][2], c[1][0]);  // blue
  EXPECT_GT(c[2][0], c[2][2]);  // red
  EXPECT_EQ(c[3], c[1]);        // symmetric scale 1: −1 and −5 both saturate
  EXPECT_EQ(c[4], c[2]);
  EXPECT_FLOAT_EQ(c[5][0], c[5][1]);  // NaN: grey
  for (const auto& rgb : c)
    for (float x : rgb) {
      EXPECT_GE(x, 0.0f);
      EXPECT_LE(x, 1.0f);
    }
  EXPECT_THROW(colour_map({0.0}, 1.0, 0.0, ColourMap::diverging), InvalidParameter);
}

TEST(ColourMap, SequentialEndpointsClampingAndNan) {
  // sRGB 0.5 is linear ((0.5 + 0.055) / 1.055)^2.4 = 0.21404.
  const auto c = colour_map({std::nan(""), -10.0, 0.0, 0.5, 1.0, 10.0}, 0.0, 1.0, ColourMap::sequential);
  ASSERT_EQ(c.size(), 6u);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(c[0][k], 0.21404, 1e-4);
  EXPECT_EQ(c[1], c[2]);  // below lo clamps to the first colour
  EXPECT_EQ(c[4], c[5]);  // above hi clamps to the last
  // Viridis: the low end is dark purple-blue, the high end bright yellow.
  EXPECT_GT(c[2][2], c[2][1]);
  EXPECT_GT(c[4][0], 0.9f);
  EXPECT_GT(c[4][1], 0.75f);
  EXPECT_LT(c[4][2], 0.05f);
  // The middle of viridis (sRGB 0.128, 0.567, 0.551) in linear RGB.
  EXPECT_NEAR(c[3][0], 0.01493, 2e-4);
  EXPECT_NEAR(c[3][1], 0.28138, 2e-4);
  EXPECT_NEAR(c[3][2], 0.26432, 2e-4);
  EXPECT_THROW(colour_map({0.0}, 0.0, std::numeric_limits<double>::infinity(), ColourMap::sequential), InvalidParameter);
}

TEST(ColourMap, SequentialIsMonotoneInLuminance) {
  std::vector<double> v;
  for (int i = 0; i <= 20; ++i) v.push_back(i / 20.0);
  const auto c = colour_map(v, 0.0, 1.0, ColourMap::sequential);
  auto lum = [](const std::array<float, 3>& x) { return 0.2126 * x[0] + 0.7152 * x[1] + 0.0722 * x[2]; };
  for (std::size_t i = 1; i < c.size(); ++i) EXPECT_GT(lum(c[i]), lum(c[i - 1]));
}

TEST(VertexRadiusRatio, EquilateralIsOneAndCubeCornersAreRightIsosceles) {
  const double rr = vertex_radius_ratio(test::icosphere(1.0, 1))[0];  // icosahedron: equilateral faces
  EXPECT_NEAR(rr, 1.0, 1e-12);
  for (double q : vertex_radius_ratio(test::cube(2.0))) EXPECT_NEAR(q, 2.0 * (std::sqrt(2.0) - 1.0), 1e-9);  // 0.828
  TriangleMesh lonely = test::cube(1.0);
  lonely.vertices.emplace_back(9, 9, 9);
  EXPECT_EQ(vertex_radius_ratio(lonely).back(), 0.0);
}

}  // namespace
}  // namespace ctmesh::curvature
