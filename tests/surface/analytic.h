#pragma once
/// \file analytic.h
/// Analytic oriented point clouds and carrier meshes for the surface tests
/// (sphere, oblate ellipsoid, torus), all seeded.

#include "core/mesh.h"
#include "core/point_cloud.h"

#include <Eigen/Geometry>

#include <Eigen/Core>

#include <cmath>
#include <functional>
#include <map>
#include <random>
#include <utility>

namespace ctmesh::surface::test {

inline constexpr double kPi = 3.14159265358979323846;

/// Adds Gaussian noise of sigma_mm along the normal and tilts normals by ~sigma_deg.
inline void add_noise(PointCloud& pc, double sigma_mm, double sigma_deg, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  for (std::size_t i = 0; i < pc.size(); ++i) {
    pc.points[i] += sigma_mm * g(rng) * pc.normals[i];
    const Eigen::Vector3d t{g(rng), g(rng), g(rng)};
    pc.normals[i] = (pc.normals[i] + (sigma_deg * kPi / 180.0) * (t - t.dot(pc.normals[i]) * pc.normals[i])).normalized();
  }
}

inline PointCloud finish(PointCloud pc) {
  pc.slice.assign(pc.size(), -1);
  pc.source.assign(pc.size(), PointSource::contour);
  return pc;
}

/// Uniform samples of the ellipsoid x²/a² + y²/b² + z²/c² = 1 centred at `centre`, mean spacing ≈ spacing_mm.
inline PointCloud ellipsoid_cloud(double a, double b, double c, double spacing_mm, unsigned seed,
                                  Eigen::Vector3d centre = Eigen::Vector3d::Zero()) {
  // Area of the ellipsoid (Knud Thomsen's approximation) sets the sample count.
  const double p = 1.6075;
  const double area = 4 * kPi * std::pow((std::pow(a * b, p) + std::pow(a * c, p) + std::pow(b * c, p)) / 3, 1 / p);
  const std::size_t target = static_cast<std::size_t>(area / (spacing_mm * spacing_mm));
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const double smax = std::max({a * b, a * c, b * c});
  PointCloud pc;
  while (pc.size() < target) {
    Eigen::Vector3d u{g(rng), g(rng), g(rng)};
    u.normalize();
    // Area scale of x = D u on the unit sphere: det(D) · ‖D⁻ᵀ u‖.
    const Eigen::Vector3d dinv(u.x() / a, u.y() / b, u.z() / c);
    const double scale = a * b * c * dinv.norm();
    if (uni(rng) * smax > scale) continue;
    const Eigen::Vector3d x(a * u.x(), b * u.y(), c * u.z());
    pc.points.push_back(centre + x);
    pc.normals.push_back(Eigen::Vector3d(x.x() / (a * a), x.y() / (b * b), x.z() / (c * c)).normalized());
  }
  return finish(std::move(pc));
}

/// Uniform samples of the torus with major radius big_r, minor radius small_r (axis z).
inline PointCloud torus_cloud(double big_r, double small_r, double spacing_mm, unsigned seed) {
  const double area = 4 * kPi * kPi * big_r * small_r;
  const std::size_t target = static_cast<std::size_t>(area / (spacing_mm * spacing_mm));
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  PointCloud pc;
  while (pc.size() < target) {
    const double u = 2 * kPi * uni(rng), v = 2 * kPi * uni(rng);
    if (uni(rng) * (big_r + small_r) > big_r + small_r * std::cos(v)) continue;
    const Eigen::Vector3d ring(big_r * std::cos(u), big_r * std::sin(u), 0);
    const Eigen::Vector3d nrm(std::cos(v) * std::cos(u), std::cos(v) * std::sin(u), std::sin(v));
    pc.points.push_back(ring + small_r * nrm);
    pc.normals.push_back(nrm);
  }
  return finish(std::move(pc));
}

/// Icosphere of radius `radius` after `levels` subdivisions (20·4^levels faces), outward CCW.
inline TriangleMesh icosphere(double radius, int levels, Eigen::Vector3d centre = Eigen::Vector3d::Zero()) {
  const double t = (1 + std::sqrt(5.0)) / 2;
  TriangleMesh m;
  m.vertices = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  m.triangles = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2}, {3, 2, 6}, {3, 6, 8},
                 {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10}, {8, 6, 7}, {9, 8, 1}};
  for (auto& v : m.vertices) v.normalize();
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      m.vertices.push_back((m.vertices[static_cast<std::size_t>(a)] + m.vertices[static_cast<std::size_t>(b)]).normalized());
      const int id = static_cast<int>(m.vertices.size()) - 1;
      mid[key] = id;
      return id;
    };
    std::vector<std::array<int, 3>> next;
    for (const auto& f : m.triangles) {
      const int ab = midpoint(f[0], f[1]), bc = midpoint(f[1], f[2]), ca = midpoint(f[2], f[0]);
      next.push_back({f[0], ab, ca});
      next.push_back({f[1], bc, ab});
      next.push_back({f[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    m.triangles = std::move(next);
  }
  for (auto& v : m.vertices) v = centre + radius * v;
  return m;
}

/// Maps every vertex of `m` through f (keeps connectivity).
inline TriangleMesh warp(TriangleMesh m, const std::function<Eigen::Vector3d(const Eigen::Vector3d&)>& f) {
  for (auto& v : m.vertices) v = f(v);
  return m;
}

/// Torus grid mesh with nu × nv quads split into triangles, outward CCW.
inline TriangleMesh torus_mesh(double big_r, double small_r, int nu, int nv) {
  TriangleMesh m;
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const double u = 2 * kPi * i / nu, v = 2 * kPi * j / nv;
      m.vertices.emplace_back((big_r + small_r * std::cos(v)) * std::cos(u),
                              (big_r + small_r * std::cos(v)) * std::sin(u), small_r * std::sin(v));
    }
  auto id = [&](int i, int j) { return ((i + nu) % nu) * nv + (j + nv) % nv; };
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      // (u, v) increasing is (∂u, ∂v) with ∂u × ∂v pointing outward on this parametrisation.
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return m;
}

}  // namespace ctmesh::surface::test
