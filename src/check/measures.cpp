#include "check/measures.h"

#include "check/edge_table.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace ctmesh::check {

double triangle_area(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  return 0.5 * (b - a).cross(c - a).norm();
}

double radius_ratio(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const double la = (b - c).norm(), lb = (c - a).norm(), lc = (a - b).norm();
  const double abc = la * lb * lc;
  const double k = triangle_area(a, b, c);
  // The relative tolerance makes ρ scale invariant; written so that NaN yields 0.
  if (!(abc > 0.0) || !(k >= 1e-14 * (la * la + lb * lb + lc * lc))) return 0.0;
  const double s = 0.5 * (la + lb + lc);
  const double rho = 8.0 * k * k / (s * abc);
  if (!std::isfinite(rho)) return 0.0;
  return std::clamp(rho, 0.0, 1.0);
}

double min_angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  // The smallest angle is opposite the shortest side: one atan2 instead of three.
  const Eigen::Vector3d p[3] = {a, b, c};
  double side[3];
  for (int i = 0; i < 3; ++i) side[i] = (p[(i + 2) % 3] - p[(i + 1) % 3]).squaredNorm();  // opposite p[i]
  if (!(side[0] > 0.0) || !(side[1] > 0.0) || !(side[2] > 0.0)) return 0.0;
  const int i = side[0] <= side[1] ? (side[0] <= side[2] ? 0 : 2) : (side[1] <= side[2] ? 1 : 2);
  const Eigen::Vector3d u = p[(i + 1) % 3] - p[i], v = p[(i + 2) % 3] - p[i];
  const double ang = std::atan2(u.cross(v).norm(), u.dot(v)) * (180.0 / M_PI);
  if (!std::isfinite(ang)) return 0.0;
  return std::min(ang, 60.0);
}

BoundingBox bounding_box(const TriangleMesh& mesh) {
  BoundingBox box;
  for (const auto& p : mesh.vertices) {
    if (!p.allFinite()) continue;
    if (box.empty) {
      box.min_mm = box.max_mm = p;
      box.empty = false;
    } else {
      box.min_mm = box.min_mm.cwiseMin(p);
      box.max_mm = box.max_mm.cwiseMax(p);
    }
  }
  return box;
}

double signed_volume_term_mm3(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                              const Eigen::Vector3d& origin) {
  return (a - origin).dot((b - origin).cross(c - origin)) / 6.0;
}

namespace {

bool in_range(const std::array<int, 3>& t, std::size_t n) {
  for (int i : t)
    if (i < 0 || static_cast<std::size_t>(i) >= n) return false;
  return true;
}

template <class F>
double sum_over_faces(const TriangleMesh& mesh, F term) {
  const std::size_t n = mesh.vertices.size();
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, mesh.triangles.size(), 16384), 0.0,
      [&](const tbb::blocked_range<std::size_t>& r, double acc) {
        for (std::size_t f = r.begin(); f < r.end(); ++f) {
          const auto& t = mesh.triangles[f];
          if (!in_range(t, n)) continue;
          acc += term(mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]);
        }
        return acc;
      },
      [](double x, double y) { return x + y; });
}

}  // namespace

double surface_area_mm2(const TriangleMesh& mesh) {
  return sum_over_faces(mesh, [](const auto& a, const auto& b, const auto& c) { return triangle_area(a, b, c); });
}

double signed_volume_mm3(const TriangleMesh& mesh) {
  const Eigen::Vector3d o = bounding_box(mesh).centre_mm();
  return sum_over_faces(mesh, [&o](const auto& a, const auto& b, const auto& c) {
    return signed_volume_term_mm3(a, b, c, o);
  });
}

Components face_components(const TriangleMesh& mesh) {
  const int nf = static_cast<int>(mesh.triangles.size());
  std::vector<std::uint8_t> use(nf);
  for (int f = 0; f < nf; ++f) use[f] = detail::face_is_valid(mesh.triangles[f], mesh.vertices.size());
  const detail::EdgeTable table = detail::build_edge_table(mesh, use);
  detail::UnionFind uf(nf);
  for (const auto& e : table.edges)
    for (int k = 1; k < e.count; ++k) uf.unite(table.edge_faces[e.begin], table.edge_faces[e.begin + k]);
  Components c;
  c.count = uf.labels(c.face_component);
  return c;
}

}  // namespace ctmesh::check
