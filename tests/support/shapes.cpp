#include "support/shapes.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <utility>

namespace ctmesh::test {

TriangleMesh icosphere(double radius_mm, int frequency, const Eigen::Vector3d& centre) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  const Eigen::Vector3d ico[12] = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                                   {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  // Counter-clockwise seen from outside.
  const int faces[20][3] = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                            {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2}, {3, 2, 6}, {3, 6, 8},
                            {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10}, {8, 6, 7}, {9, 8, 1}};
  const int n = frequency;
  TriangleMesh m;
  // A grid point is identified by its barycentric weights on the icosahedron's vertex ids, so
  // points on shared edges and corners are created once; positions are summed in id order.
  std::unordered_map<std::uint64_t, int> index;
  auto point = [&](int va, int wa, int vb, int wb, int vc, int wc) {
    std::pair<int, int> p[3] = {{va, wa}, {vb, wb}, {vc, wc}};
    std::sort(p, p + 3);
    std::uint64_t key = 0;
    Eigen::Vector3d pos = Eigen::Vector3d::Zero();
    for (auto& q : p) {
      if (q.second == 0) continue;
      key = key * 16384u + static_cast<std::uint64_t>(q.first * 1024 + q.second) + 1;
      pos += ico[q.first] * static_cast<double>(q.second);
    }
    auto it = index.find(key);
    if (it != index.end()) return it->second;
    const int id = static_cast<int>(m.vertices.size());
    m.vertices.push_back(centre + radius_mm * pos.normalized());
    index.emplace(key, id);
    return id;
  };
  for (const auto& f : faces) {
    // Row i (0..n) from vertex f[0]; column j along towards f[2].
    auto at = [&](int i, int j) { return point(f[0], n - i, f[1], i - j, f[2], j); };
    for (int i = 0; i < n; ++i)
      for (int j = 0; j <= i; ++j) {
        m.triangles.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
        if (j < i) m.triangles.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
      }
  }
  return m;
}

TriangleMesh cube(double s, const Eigen::Vector3d& o) { return box(o, o + Eigen::Vector3d::Constant(s)); }

TriangleMesh box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i)
    m.vertices.push_back(lo + (hi - lo).cwiseProduct(Eigen::Vector3d(i & 1, (i >> 1) & 1, (i >> 2) & 1)));
  // Vertex i has x = bit 0, y = bit 1, z = bit 2. Two triangles per face, outward.
  m.triangles = {{0, 2, 3}, {0, 3, 1},   // z = 0, normal -z
                 {4, 5, 7}, {4, 7, 6},   // z = 1, +z
                 {0, 1, 5}, {0, 5, 4},   // y = 0, -y
                 {2, 6, 7}, {2, 7, 3},   // y = 1, +y
                 {0, 4, 6}, {0, 6, 2},   // x = 0, -x
                 {1, 3, 7}, {1, 7, 5}};  // x = 1, +x
  return m;
}

TriangleMesh torus(double R, double r, int nu, int nv) {
  TriangleMesh m;
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const double u = 2 * M_PI * i / nu, v = 2 * M_PI * j / nv;
      m.vertices.emplace_back((R + r * std::cos(v)) * std::cos(u), (R + r * std::cos(v)) * std::sin(u), r * std::sin(v));
    }
  auto id = [&](int i, int j) { return ((i + nu) % nu) * nv + (j + nv) % nv; };
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      // d/du x d/dv points outward for this parametrisation.
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      m.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return m;
}

TriangleMesh split_at_centroids(const TriangleMesh& m) {
  TriangleMesh s;
  s.vertices = m.vertices;
  for (const auto& t : m.triangles) {
    const int c = static_cast<int>(s.vertices.size());
    s.vertices.push_back((m.vertices[t[0]] + m.vertices[t[1]] + m.vertices[t[2]]) / 3.0);
    s.triangles.push_back({t[0], t[1], c});
    s.triangles.push_back({t[1], t[2], c});
    s.triangles.push_back({t[2], t[0], c});
  }
  return s;
}

TriangleMesh concat(const TriangleMesh& a, const TriangleMesh& b) {
  TriangleMesh m = a;
  const int off = static_cast<int>(a.vertices.size());
  m.vertices.insert(m.vertices.end(), b.vertices.begin(), b.vertices.end());
  for (auto t : b.triangles) m.triangles.push_back({t[0] + off, t[1] + off, t[2] + off});
  return m;
}

TriangleMesh flipped(TriangleMesh m) {
  for (auto& t : m.triangles) std::swap(t[1], t[2]);
  return m;
}

}  // namespace ctmesh::test
