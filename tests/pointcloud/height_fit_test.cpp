// Tests of the local surface models of pointcloud/height_fit.h on exact oriented samples of
// analytic surfaces: the algebraic sphere reproduces spheres and planes, and on a thin cylinder
// whose support wraps around it the sphere's projection is nearer the truth than the height
// field's (why the optimisation re-projects onto it, surface/optimize.h).

#include "pointcloud/height_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

namespace ctmesh::pointcloud {
namespace {

constexpr double kPi = 3.14159265358979323846;

/// Gaussian weights of width half the support, as CoverSolver::fit_near() uses them.
std::vector<double> weights(const PointCloud& c, const Eigen::Vector3d& x, double h) {
  std::vector<double> w;
  for (const auto& p : c.points) w.push_back(std::exp(-(p - x).squaredNorm() / (2 * 0.25 * h * h)));
  return w;
}

std::vector<std::size_t> all(const PointCloud& c) {
  std::vector<std::size_t> idx(c.size());
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  return idx;
}

/// Samples of the cap of a sphere (centre 0, radius r) within `half_angle` of +z.
PointCloud sphere_cap(double r, double half_angle) {
  PointCloud c;
  for (int i = 0; i <= 8; ++i)
    for (int j = 0; j < 16; ++j) {
      const double t = half_angle * i / 8.0, ph = 2 * kPi * j / 16.0;
      const Eigen::Vector3d n(std::sin(t) * std::cos(ph), std::sin(t) * std::sin(ph), std::cos(t));
      c.points.push_back(r * n);
      c.normals.push_back(n);
      if (i == 0) break;
    }
  return c;
}

TEST(AlgebraicSphere, ReproducesASphereExactly) {
  const double r = 2.0;
  const PointCloud c = sphere_cap(r, 0.8);
  const Eigen::Vector3d x(0.1, -0.05, r + 0.15);  // off the surface
  const AlgebraicSphere s = fit_algebraic_sphere(c, all(c), weights(c, x, 1.5), x, 1.5);
  ASSERT_TRUE(s.valid);
  const Eigen::Vector3d q = s.project(x);
  EXPECT_NEAR(q.norm(), r, 1e-9);
  EXPECT_NEAR((q.normalized() - x.normalized()).norm(), 0.0, 1e-9);  // radial projection
  EXPECT_NEAR((s.normal_at(q) - q.normalized()).norm(), 0.0, 1e-9);   // outward
  EXPECT_NEAR(2 * s.u4, 1.0 / r, 1e-9);                                // convex: u4 > 0
}

TEST(AlgebraicSphere, ReproducesAPlaneAndRejectsTooFewPoints) {
  PointCloud c;
  for (int i = -3; i <= 3; ++i)
    for (int j = -3; j <= 3; ++j) {
      c.points.emplace_back(0.2 * i, 0.2 * j, 0.5);
      c.normals.emplace_back(0, 0, 1);
    }
  const Eigen::Vector3d x(0.05, 0.1, 0.8);
  const AlgebraicSphere s = fit_algebraic_sphere(c, all(c), weights(c, x, 1.0), x, 1.0);
  ASSERT_TRUE(s.valid);
  EXPECT_NEAR((s.project(x) - Eigen::Vector3d(0.05, 0.1, 0.5)).norm(), 0.0, 1e-9);
  EXPECT_NEAR(s.normal_at(x).z(), 1.0, 1e-12);
  const std::vector<std::size_t> three = {0, 1, 2};
  EXPECT_FALSE(fit_algebraic_sphere(c, three, {1.0, 1.0, 1.0}, x, 1.0).valid);
}

TEST(AlgebraicSphere, NearerThanTheHeightFieldOnAThinCylinder) {
  // A cylinder of radius 0.95 mm (the vertebra phantom's processes) along x, sampled 60° either
  // side of +z over a length of 3 mm: the support of 40 points there spans about its radius.
  const double r = 0.95;
  PointCloud c;
  for (int i = -6; i <= 6; ++i)
    for (int j = -6; j <= 6; ++j) {
      const double t = (kPi / 3) * j / 6.0;
      const Eigen::Vector3d n(0, std::sin(t), std::cos(t));
      c.points.push_back(Eigen::Vector3d(0.25 * i, 0, 0) + r * n);
      c.normals.push_back(n);
    }
  for (double off : {0.1, 0.3}) {  // a vertex beside the crest
    const Eigen::Vector3d on = r * Eigen::Vector3d(0, std::sin(off), std::cos(off));
    const Eigen::Vector3d x = on + 0.05 * on.normalized();
    const std::vector<double> w = weights(c, x, 1.2);
    const AlgebraicSphere s = fit_algebraic_sphere(c, all(c), w, x, 1.2);
    Eigen::Vector3d mean_n = Eigen::Vector3d::Zero();
    for (std::size_t k = 0; k < c.size(); ++k) mean_n += w[k] * c.normals[k];
    const LocalFit h = fit_height(c, all(c), w, x, mean_n.normalized(), 1.2);
    ASSERT_TRUE(s.valid);
    ASSERT_TRUE(h.valid);
    auto dist = [&](const Eigen::Vector3d& p) { return std::abs(std::hypot(p.y(), p.z()) - r); };
    const double ds = dist(s.project(x)), dh = dist(h.project(x));
    EXPECT_LT(ds, dh) << "at " << off;
    std::printf("%.1f rad beside the crest: sphere %.4f mm, height field %.4f mm off the cylinder\n", off, ds, dh);
    EXPECT_LT(ds, 0.01) << "at " << off;
  }
}

}  // namespace
}  // namespace ctmesh::pointcloud
