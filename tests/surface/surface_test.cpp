// Tests of src/surface: spherical cover, dual connectivity, optimisation, reconstruct_surface.
#include "surface/dual_mesh.h"
#include "surface/spherical_cover.h"

#include "analytic.h"
#include "core/errors.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <map>
#include <cmath>
#include <vector>

using namespace ctmesh;
using namespace ctmesh::surface;
using namespace ctmesh::surface::test;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

TEST(CoverParams, DocumentedDefaults) {
  const CoverParams p;
  EXPECT_DOUBLE_EQ(p.t_err, 1e-5);
  EXPECT_DOUBLE_EQ(p.t_a, 2.0);
  EXPECT_DOUBLE_EQ(p.r_min_mm, 0.3);
  EXPECT_DOUBLE_EQ(p.r_max_rel, 0.05);
  EXPECT_DOUBLE_EQ(p.cover_factor, 1.0);
  EXPECT_EQ(p.aux_method, AuxPointMethod::mls_height_fit);
  EXPECT_EQ(p.normalisation, ErrorNormalisation::unit_diagonal);
  EXPECT_NO_THROW(p.validate());
}

TEST(CoverParams, ValidateNamesTheBadField) {
  CoverParams p;
  p.t_a = 0.5;
  try {
    p.validate();
    FAIL() << "expected InvalidParameter";
  } catch (const InvalidParameter& e) {
    EXPECT_NE(std::string(e.what()).find("t_a"), std::string::npos);
  }
  CoverParams q;
  q.r_max_rel = 0;
  EXPECT_THROW(q.validate(), InvalidParameter);
  CoverParams r;
  r.min_support = 3;
  EXPECT_THROW(r.validate(), InvalidParameter);
}

TEST(SphericalCover, RejectsEmptyOrUnorientedCloud) {
  PointCloud empty;
  EXPECT_THROW(spherical_cover(empty), InvalidInput);
  PointCloud no_normals;
  no_normals.points = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_THROW(spherical_cover(no_normals), InvalidInput);
}

TEST(SphericalCover, AuxPointsLieOnAnalyticSphere) {
  const double radius = 8.0;
  PointCloud pc = ellipsoid_cloud(radius, radius, radius, 0.12, 1);
  add_noise(pc, 0.02, 2.0, 2);
  const CoverResult res = spherical_cover(pc);
  ASSERT_GT(res.spheres.size(), 100u);
  double sum = 0, worst = 0, ndev = 0;
  for (const auto& s : res.spheres) {
    const double d = std::abs(s.aux_point.norm() - radius);
    sum += d;
    worst = std::max(worst, d);
    ndev = std::max(ndev, std::acos(std::clamp(s.normal.dot(s.aux_point.normalized()), -1.0, 1.0)) * 180 / kPi);
    EXPECT_LE((s.aux_point - s.centre).norm(), s.radius_mm * (1 + 1e-9));
  }
  const double mean = sum / static_cast<double>(res.spheres.size());
  RecordProperty("aux_mean_mm", std::to_string(mean));
  EXPECT_LT(mean, 0.01) << "noise 0.02 mm should be averaged out";
  EXPECT_LT(worst, 0.05);
  EXPECT_LT(ndev, 5.0);
  EXPECT_LT(res.report.fallback_rate, 0.05);
  EXPECT_EQ(res.report.spheres, res.spheres.size());
  // Every point is covered by some sphere (α = 1).
  for (std::size_t i = 0; i < pc.size(); i += 37) {
    bool covered = false;
    for (const auto& s : res.spheres) covered = covered || (pc.points[i] - s.centre).norm() <= s.radius_mm * (1 + 1e-9);
    ASSERT_TRUE(covered) << "point " << i;
  }
}

TEST(SphericalCover, RadiiFollowCurvature) {
  // Oblate ellipsoid: flat at the poles (κ = c/a² ≈ 0.028 /mm), sharp at the rim (κ = a/c² = 0.75 /mm).
  const double a = 12, c = 4;
  PointCloud pc = ellipsoid_cloud(a, a, c, 0.15, 3);
  add_noise(pc, 0.002, 0.2, 4);
  CoverParams params;
  params.t_err = 1e-4;  // the shape is small (L ≈ 34 mm): a larger threshold lets curvature, not noise, bind
  const CoverResult res = spherical_cover(pc, params);
  std::vector<double> pole, rim;
  for (const auto& s : res.spheres) {
    if (std::abs(s.centre.z()) > 0.95 * c) pole.push_back(s.radius_mm);
    if (std::abs(s.centre.z()) < 0.2 * c) rim.push_back(s.radius_mm);
  }
  ASSERT_GE(pole.size(), 3u);
  ASSERT_GE(rim.size(), 10u);
  EXPECT_GT(median(pole), 1.5 * median(rim)) << "pole " << median(pole) << " rim " << median(rim);
  EXPECT_GE(res.report.radius_min_mm, params.r_min_mm * (1 - 1e-9));
  EXPECT_LE(res.report.radius_max_mm, res.report.r_max_mm * (1 + 1e-9));
}

TEST(SphericalCover, DeterministicAndJson) {
  PointCloud pc = ellipsoid_cloud(6, 5, 4, 0.15, 5);
  add_noise(pc, 0.02, 2.0, 6);
  const CoverResult a = spherical_cover(pc), b = spherical_cover(pc);
  ASSERT_EQ(a.spheres.size(), b.spheres.size());
  for (std::size_t i = 0; i < a.spheres.size(); ++i) {
    EXPECT_EQ(a.spheres[i].centre_index, b.spheres[i].centre_index);
    EXPECT_EQ(a.spheres[i].radius_mm, b.spheres[i].radius_mm);
    EXPECT_EQ(a.spheres[i].aux_point, b.spheres[i].aux_point);
  }
  const nlohmann::json j = to_json(a.report);
  EXPECT_EQ(j.at("spheres").get<std::size_t>(), a.spheres.size());
  EXPECT_GT(j.at("radius_mm").at("median").get<double>(), 0.0);
}

// ---------------------------------------------------------------- dual mesh

namespace {

struct Topology {
  bool closed_oriented = false;
  long euler = 0;
  double signed_volume = 0;
};

Topology topology(const TriangleMesh& m) {
  Topology t;
  std::map<std::pair<int, int>, int> directed;
  for (const auto& f : m.triangles)
    for (int k = 0; k < 3; ++k) ++directed[{f[static_cast<std::size_t>(k)], f[static_cast<std::size_t>((k + 1) % 3)]}];
  bool ok = !m.triangles.empty();
  for (const auto& kv : directed) {
    auto it = directed.find({kv.first.second, kv.first.first});
    ok = ok && kv.second == 1 && it != directed.end() && it->second == 1;
  }
  std::vector<char> used(m.vertices.size(), 0);
  for (const auto& f : m.triangles)
    for (int v : f) used[static_cast<std::size_t>(v)] = 1;
  const long nv = std::count(used.begin(), used.end(), 1);
  t.closed_oriented = ok && nv == static_cast<long>(m.vertices.size());
  t.euler = nv - static_cast<long>(directed.size() / 2) + static_cast<long>(m.triangles.size());
  for (const auto& f : m.triangles)
    t.signed_volume += m.vertices[static_cast<std::size_t>(f[0])].dot(
                           m.vertices[static_cast<std::size_t>(f[1])].cross(m.vertices[static_cast<std::size_t>(f[2])])) /
                       6.0;
  return t;
}

}  // namespace

TEST(ConnectivityParams, DefaultsAndValidate) {
  const ConnectivityParams p;
  EXPECT_EQ(p.label_neighbours, 8);
  EXPECT_EQ(p.max_repair_rounds, 50);
  EXPECT_EQ(p.small_cluster_vertices, 4);
  EXPECT_DOUBLE_EQ(p.fold_cos, 0.1);
  EXPECT_NO_THROW(p.validate());
  ConnectivityParams q;
  q.label_neighbours = 0;
  EXPECT_THROW(q.validate(), InvalidParameter);
}

TEST(DualMesh, RejectsOpenCarrier) {
  PointCloud pc = ellipsoid_cloud(5, 5, 5, 0.2, 7);
  const CoverResult cov = spherical_cover(pc);
  TriangleMesh open = icosphere(5.0, 1);
  open.triangles.pop_back();
  EXPECT_THROW(dual_mesh(cov.spheres, open, pc), InvalidInput);
}

TEST(DualMesh, SphereCarrierGivesClosedGenusZero) {
  const double radius = 8.0;
  PointCloud pc = ellipsoid_cloud(radius, radius, radius, 0.15, 8);
  add_noise(pc, 0.02, 2.0, 9);
  const CoverResult cov = spherical_cover(pc);
  // A carrier that is only topologically right: a slightly too large, bumpy icosphere.
  const TriangleMesh carrier = warp(icosphere(radius, 4), [&](const Eigen::Vector3d& v) {
    return v * (1.03 + 0.02 * std::sin(3 * v.x()) * std::cos(2 * v.y()));
  });
  const DualResult d = dual_mesh(cov.spheres, carrier, pc);
  EXPECT_TRUE(d.report.valid) << nlohmann::json(to_json(d.report)).dump();
  EXPECT_TRUE(d.report.closed_oriented_manifold);
  const Topology t = topology(d.mesh);
  EXPECT_TRUE(t.closed_oriented);
  EXPECT_EQ(t.euler, 2);
  EXPECT_GT(t.signed_volume, 0.0);
  EXPECT_EQ(d.spheres.size(), d.mesh.vertices.size());
  EXPECT_NEAR(t.signed_volume, 4.0 / 3.0 * kPi * radius * radius * radius, 0.03 * 4.0 / 3.0 * kPi * radius * radius * radius);
}

TEST(DualMesh, TorusCarrierGivesClosedGenusOne) {
  PointCloud pc = torus_cloud(10, 3, 0.15, 10);
  add_noise(pc, 0.02, 2.0, 11);
  const CoverResult cov = spherical_cover(pc);
  const TriangleMesh carrier = torus_mesh(10, 3.1, 160, 48);
  const DualResult d = dual_mesh(cov.spheres, carrier, pc);
  EXPECT_TRUE(d.report.valid) << nlohmann::json(to_json(d.report)).dump();
  const Topology t = topology(d.mesh);
  EXPECT_TRUE(t.closed_oriented);
  EXPECT_EQ(t.euler, 0) << "genus 1";
  EXPECT_GT(t.signed_volume, 0.0);
  RecordProperty("dual_report", nlohmann::json(to_json(d.report)).dump());
}
