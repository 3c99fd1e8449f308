// Tests of src/smooth on analytic meshes: documented defaults, parameter checks, noise
// reduction, shrinkage (Laplacian vs Taubin / HC), linear precision of the cotangent weights,
// Fleishman's bilateral filter on a cube (edges kept) and its edge-connected neighbourhood,
// and the `ctmesh smooth` command.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <map>
#include <random>
#include <tuple>

#include "support/params_check.h"
#include "check/measures.h"
#include "core/errors.h"
#include "exporters/export.h"
#include "meshio/read_mesh.h"
#include "smooth/smooth.h"
#include "support/shapes.h"
#include "support/test_paths.h"

namespace ctmesh {
namespace {

using smooth::Method;
using smooth::SmoothParams;
using smooth::Weights;

// Moves every vertex of a sphere mesh (centre 0) radially by N(0, sigma), seeded.
TriangleMesh radial_noise(TriangleMesh m, double sigma, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, sigma);
  for (auto& v : m.vertices) v += g(rng) * v.normalized();
  return m;
}

// Standard deviation of |x| over the vertices (roughness of a sphere mesh about its own mean radius).
double radius_sd(const TriangleMesh& m) {
  double s = 0, s2 = 0;
  for (const auto& v : m.vertices) {
    s += v.norm();
    s2 += v.squaredNorm();
  }
  const double n = static_cast<double>(m.vertices.size());
  return std::sqrt(std::max(0.0, s2 / n - (s / n) * (s / n)));
}

SmoothParams params(Method method, int iterations) {
  SmoothParams p;
  p.method = method;
  p.iterations = iterations;
  return p;
}

// Closed cube [0, s]^3 with every face an n x n grid of squares split in two, vertices shared
// on edges and corners, counter-clockwise seen from outside.
TriangleMesh grid_cube(double s, int n) {
  TriangleMesh m;
  std::map<std::tuple<int, int, int>, int> id;
  auto vertex = [&](int i, int j, int k) {
    const auto key = std::make_tuple(i, j, k);
    auto it = id.find(key);
    if (it != id.end()) return it->second;
    const int v = static_cast<int>(m.vertices.size());
    m.vertices.emplace_back(s * i / n, s * j / n, s * k / n);
    id.emplace(key, v);
    return v;
  };
  // For each axis and side: the face spanned by the two other axes (u, w) with u × w = outward.
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      const int ua = (axis + 1) % 3, wa = (axis + 2) % 3;
      for (int a = 0; a < n; ++a)
        for (int b = 0; b < n; ++b) {
          int q[4];
          const int corners[4][2] = {{a, b}, {a + 1, b}, {a + 1, b + 1}, {a, b + 1}};
          for (int c = 0; c < 4; ++c) {
            int ijk[3];
            ijk[axis] = side * n;
            ijk[ua] = corners[c][0];
            ijk[wa] = corners[c][1];
            q[c] = vertex(ijk[0], ijk[1], ijk[2]);
          }
          if (side == 1) {
            m.triangles.push_back({q[0], q[1], q[2]});
            m.triangles.push_back({q[0], q[2], q[3]});
          } else {
            m.triangles.push_back({q[0], q[2], q[1]});
            m.triangles.push_back({q[0], q[3], q[2]});
          }
        }
    }
  return m;
}

// |signed distance| to the box [0, s]^3.
double box_distance(const Eigen::Vector3d& p, double s) {
  const Eigen::Vector3d h = Eigen::Vector3d::Constant(s / 2);
  const Eigen::Vector3d q = (p - h).cwiseAbs() - h;
  const double outside = q.cwiseMax(0.0).norm();
  const double inside = std::min(q.maxCoeff(), 0.0);
  return std::abs(outside + inside);
}

TEST(SmoothParams, DefaultsMatchTheHeader) {
  const SmoothParams p;
  EXPECT_EQ(p.method, Method::laplacian);
  EXPECT_EQ(p.iterations, 10);
  EXPECT_EQ(p.weights, Weights::uniform);
  EXPECT_DOUBLE_EQ(p.lambda, 1.0);
  EXPECT_DOUBLE_EQ(p.taubin_lambda, 0.6307);
  EXPECT_DOUBLE_EQ(p.taubin_mu, -0.6732);
  EXPECT_DOUBLE_EQ(p.hc_alpha, 0.1);
  EXPECT_DOUBLE_EQ(p.hc_beta, 0.5);
  EXPECT_DOUBLE_EQ(p.bilateral_sigma_c_mm, 0.0);
  EXPECT_DOUBLE_EQ(p.bilateral_sigma_s_mm, 0.0);
  EXPECT_NO_THROW(p.validate());
}

TEST(SmoothParams, ValidateNamesTheBadField) {
  SmoothParams p;
  p.iterations = -1;
  test::expect_invalid_field(p, "iterations");
  p = {};
  p.lambda = 0;
  test::expect_invalid_field(p, "lambda");
  p = {};
  p.taubin_mu = -0.5;  // not < -taubin_lambda
  test::expect_invalid_field(p, "taubin_mu");
  p = {};
  p.hc_alpha = 1.5;
  test::expect_invalid_field(p, "hc_alpha");
  p = {};
  p.hc_beta = -0.1;
  test::expect_invalid_field(p, "hc_beta");
  p = {};
  p.bilateral_sigma_c_mm = -1;
  test::expect_invalid_field(p, "bilateral_sigma_c_mm");
  p = {};
  p.bilateral_sigma_s_mm = std::nan("");
  test::expect_invalid_field(p, "bilateral_sigma_s_mm");
  EXPECT_THROW(smooth::parse_method("gauss"), InvalidParameter);
  EXPECT_THROW(smooth::parse_weights("mean"), InvalidParameter);
  EXPECT_EQ(smooth::parse_method("hc"), Method::hc);
  EXPECT_EQ(smooth::parse_weights("cotangent"), Weights::cotangent);
}

TEST(Smooth, BadInputIsRefused) {
  TriangleMesh m = test::cube(1.0);
  m.triangles[3][1] = 99;
  EXPECT_THROW(smooth::smooth_mesh(m), InvalidInput);
  m = test::cube(1.0);
  m.vertices[2].x() = std::nan("");
  EXPECT_THROW(smooth::smooth_mesh(m), InvalidInput);
}

TEST(Smooth, ZeroIterationsReturnTheInput) {
  const TriangleMesh m = radial_noise(test::icosphere(5.0, 8), 0.05, 3);
  for (Method method : {Method::laplacian, Method::taubin, Method::hc, Method::bilateral}) {
    const auto r = smooth::smooth_mesh(m, params(method, 0));
    EXPECT_EQ(r.mesh.vertices, m.vertices);
    EXPECT_EQ(r.mesh.triangles, m.triangles);
    EXPECT_EQ(r.report.max_displacement_mm, 0.0);
  }
}

TEST(Smooth, EveryMethodReducesNoiseOnASphere) {
  const TriangleMesh clean = test::icosphere(10.0, 24);
  const TriangleMesh noisy = radial_noise(clean, 0.1, 7);
  const double before = radius_sd(noisy);
  ASSERT_GT(before, 0.08);
  for (Method method : {Method::laplacian, Method::taubin, Method::hc, Method::bilateral}) {
    for (Weights w : {Weights::uniform, Weights::cotangent}) {
      if (method == Method::bilateral && w == Weights::cotangent) continue;
      SmoothParams p = params(method, method == Method::bilateral ? 2 : 5);
      p.weights = w;
      const auto r = smooth::smooth_mesh(noisy, p);
      const double after = radius_sd(r.mesh);
      EXPECT_LT(after, 0.6 * before) << smooth::to_string(method) << " " << smooth::to_string(w);
      EXPECT_EQ(r.mesh.triangles, noisy.triangles);
      // The report's measures are the check/ measures of the two meshes.
      EXPECT_DOUBLE_EQ(r.report.volume_before_mm3, check::signed_volume_mm3(noisy));
      EXPECT_DOUBLE_EQ(r.report.volume_after_mm3, check::signed_volume_mm3(r.mesh));
      EXPECT_DOUBLE_EQ(r.report.area_after_mm2, check::surface_area_mm2(r.mesh));
      double dmax = 0;
      for (std::size_t v = 0; v < noisy.vertices.size(); ++v)
        dmax = std::max(dmax, (r.mesh.vertices[v] - noisy.vertices[v]).norm());
      EXPECT_DOUBLE_EQ(r.report.max_displacement_mm, dmax);
      EXPECT_GT(r.report.mean_displacement_mm, 0.0);
    }
  }
}

TEST(Smooth, LaplacianShrinksASphereTaubinAndHcMuchLess) {
  const TriangleMesh sphere = test::icosphere(10.0, 16);
  const double v0 = check::signed_volume_mm3(sphere);
  const double lap = smooth::smooth_mesh(sphere, params(Method::laplacian, 20)).report.volume_change();
  const double tau = smooth::smooth_mesh(sphere, params(Method::taubin, 20)).report.volume_change();
  const double hc = smooth::smooth_mesh(sphere, params(Method::hc, 20)).report.volume_change();
  EXPECT_GT(v0, 0.0);
  EXPECT_LT(lap, -0.02) << "Laplacian must shrink a sphere";
  EXPECT_LT(std::abs(tau), 0.2 * std::abs(lap)) << "Taubin " << tau << " vs Laplacian " << lap;
  EXPECT_LT(std::abs(hc), 0.2 * std::abs(lap)) << "HC " << hc << " vs Laplacian " << lap;
  // λ = 0.5 shrinks less than λ = 1 at the same iteration count.
  SmoothParams half = params(Method::laplacian, 20);
  half.lambda = 0.5;
  const double lap_half = smooth::smooth_mesh(sphere, half).report.volume_change();
  EXPECT_LT(lap, lap_half);
  EXPECT_LT(lap_half, 0.0);
}

// Triangulated plane with rows offset by half a step (near-equilateral), jittered a little:
// every pair of angles opposite an edge sums to < 180°, so no cotangent weight is clamped.
TriangleMesh jittered_plane(int n, unsigned seed) {
  TriangleMesh m;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.08, 0.08);
  const double h = std::sqrt(3.0) / 2.0;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) m.vertices.push_back(Eigen::Vector3d{i + 0.5 * (j % 2) + u(rng), j * h + u(rng), 0.0});
  auto id = [n](int i, int j) { return j * (n + 1) + i; };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      if (j % 2 == 0) {
        m.triangles.push_back({id(i, j), id(i + 1, j), id(i, j + 1)});
        m.triangles.push_back({id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)});
      } else {
        m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
        m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      }
    }
  return m;
}

TEST(Smooth, CotangentWeightsHaveLinearPrecisionOnAPlane) {
  const int n = 12;
  const TriangleMesh plane = jittered_plane(n, 5);
  SmoothParams p = params(Method::laplacian, 1);
  p.lambda = 1.0;
  p.weights = Weights::cotangent;
  const auto cot = smooth::smooth_mesh(plane, p);
  p.weights = Weights::uniform;
  const auto uni = smooth::smooth_mesh(plane, p);
  double cot_max = 0, uni_max = 0;
  for (int j = 1; j < n; ++j)
    for (int i = 1; i < n; ++i) {
      const int v = j * (n + 1) + i;
      cot_max = std::max(cot_max, (cot.mesh.vertices[v] - plane.vertices[v]).norm());
      uni_max = std::max(uni_max, (uni.mesh.vertices[v] - plane.vertices[v]).norm());
    }
  EXPECT_LT(cot_max, 1e-9) << "interior vertices of a flat mesh are fixed points of the cotangent Laplacian";
  EXPECT_GT(uni_max, 0.01) << "the uniform umbrella moves them (tangential drift)";
}

TEST(Smooth, BilateralKeepsCubeEdgesBetterThanLaplacian) {
  const double s = 10.0;
  const int n = 20;  // 0.5 mm grid
  TriangleMesh noisy = grid_cube(s, n);
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0.0, 0.05);
  for (auto& v : noisy.vertices) v += Eigen::Vector3d{g(rng), g(rng), g(rng)};

  SmoothParams bp = params(Method::bilateral, 2);
  bp.bilateral_sigma_c_mm = 0.5;  // the grid step, like σ_c = Δz on CT meshes
  const auto bil = smooth::smooth_mesh(noisy, bp);
  const auto lap = smooth::smooth_mesh(noisy, params(Method::laplacian, 2));
  EXPECT_DOUBLE_EQ(bil.report.sigma_c_mm, 0.5);
  EXPECT_GT(bil.report.sigma_s_mm, 0.0);
  EXPECT_GT(bil.report.mean_neighbourhood, 6.0);

  // Error to the true cube near its edges (within one grid step of two faces) and on the faces.
  auto errors = [&](const TriangleMesh& m, double& edge_err, double& face_err) {
    double se = 0, sf = 0;
    int ne = 0, nf = 0;
    const TriangleMesh ref = grid_cube(s, n);
    for (std::size_t v = 0; v < m.vertices.size(); ++v) {
      const Eigen::Vector3d& p0 = ref.vertices[v];
      int on = 0;
      for (int a = 0; a < 3; ++a) on += (p0[a] < 0.75 || p0[a] > s - 0.75) ? 1 : 0;
      const double d = box_distance(m.vertices[v], s);
      if (on >= 2) {
        se += d;
        ++ne;
      } else if (on == 1) {
        sf += d;
        ++nf;
      }
    }
    edge_err = se / ne;
    face_err = sf / nf;
  };
  double e_noisy, f_noisy, e_bil, f_bil, e_lap, f_lap;
  errors(noisy, e_noisy, f_noisy);
  errors(bil.mesh, e_bil, f_bil);
  errors(lap.mesh, e_lap, f_lap);
  EXPECT_LT(f_bil, 0.8 * f_noisy) << "bilateral denoises the flat faces";
  EXPECT_LT(e_bil, 0.5 * e_lap) << "edges: bilateral " << e_bil << " mm vs Laplacian " << e_lap << " mm";
  EXPECT_LT(bil.report.volume_change(), 0.0);
  EXPECT_GT(bil.report.volume_change(), lap.report.volume_change()) << "Laplacian rounds the cube more";
}

TEST(Smooth, BilateralNeighbourhoodFollowsMeshEdges) {
  // Two flat, disconnected sheets 0.3 mm apart; σ_c = 1 mm puts the other sheet within 2σ_c
  // in space, but not along edges, so a flat sheet must not move at all.
  TriangleMesh a = jittered_plane(10, 1);
  TriangleMesh b = a;
  for (auto& v : b.vertices) v.z() += 0.3;
  const TriangleMesh both = test::concat(a, b);
  SmoothParams p = params(Method::bilateral, 2);
  p.bilateral_sigma_c_mm = 1.0;
  p.bilateral_sigma_s_mm = 0.3;
  const auto r = smooth::smooth_mesh(both, p);
  EXPECT_LT(r.report.max_displacement_mm, 1e-12);
  // Control: the same sheets joined by one triangle strip would be neighbours; instead check
  // that a bump on sheet a is smoothed (the filter is active).
  TriangleMesh bumped = both;
  bumped.vertices[5 * 11 + 5].z() += 0.2;
  const auto rb = smooth::smooth_mesh(bumped, p);
  EXPECT_GT(rb.report.max_displacement_mm, 0.01);
}

TEST(SmoothCommand, WritesTheSmoothedMeshAndReport) {
  const auto dir = test::scratch_dir();
  const auto in = dir / "sphere.stl", out = dir / "smooth.ply", rep = dir / "r.json";
  exporters::write_mesh(radial_noise(test::icosphere(10.0, 12), 0.05, 2), in);
  std::string log;
  ASSERT_EQ(test::run_command(test::ctmesh_exe().string() + " smooth '" + in.string() + "' --method taubin --iterations 5 -o '" +
                                  out.string() + "' --report '" + rep.string() + "' --quiet",
                              &log),
            0)
      << log;
  const TriangleMesh m = meshio::read_mesh(out);
  EXPECT_EQ(m.triangles.size(), 20u * 144u);
  std::ifstream f(rep);
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["smooth"]["method"], "taubin");
  EXPECT_EQ(j["smooth"]["iterations"], 5);
  EXPECT_GT(j["smooth"]["max_displacement_mm"].get<double>(), 0.0);

  EXPECT_EQ(test::run_command(test::ctmesh_exe().string() + " smooth '" + in.string() + "' --method gauss -o '" +
                                  out.string() + "'",
                              &log),
            2)
      << log;
  EXPECT_EQ(test::run_command(test::ctmesh_exe().string() + " smooth '" + (dir / "missing.stl").string() + "' -o '" +
                                  out.string() + "'",
                              &log),
            2)
      << log;
  EXPECT_EQ(test::run_command(test::ctmesh_exe().string() + " smooth '" + in.string() + "' --iterations -3 -o '" +
                                  out.string() + "'",
                              &log),
            2)
      << log;
}

}  // namespace
}  // namespace ctmesh
