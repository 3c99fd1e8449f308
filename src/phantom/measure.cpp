// Numerical reference measures of a shape: marching-tetrahedra volume / area and
// digital topology. Both work in the shape's local frame (measures are pose-invariant).

#include "phantom/phantom.h"

#include "core/errors.h"
#include "core/timer.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <deque>
#include <sstream>
#include <unordered_map>
#include <vector>

namespace ctmesh::phantom {
namespace {

using Vec3 = Eigen::Vector3d;

std::string num(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

// Inside/outside of every node of one z layer, decided by a quadtree: a square block whose
// centre value exceeds its half-diagonal has one sign throughout (the field is 1-Lipschitz
// with |field| <= distance), so only nodes near the surface are evaluated one by one.
struct Layer {
  int nx = 0, ny = 0;
  std::vector<std::uint8_t> in;
};

void classify_block(const Shape& s, const Vec3& lo, double h, double z, int i0, int j0, int size, Layer& L) {
  const int i1 = std::min(i0 + size, L.nx), j1 = std::min(j0 + size, L.ny);
  if (i0 >= i1 || j0 >= j1) return;
  if (size > 2) {
    const double ci = 0.5 * (i0 + i1 - 1), cj = 0.5 * (j0 + j1 - 1);
    const double f = s.local_field(Vec3(lo.x() + ci * h, lo.y() + cj * h, z));
    const double half = 0.5 * h * std::hypot(i1 - 1 - i0, j1 - 1 - j0);
    if (std::abs(f) > half * (1.0 + 1e-9) + 1e-12) {
      const std::uint8_t v = f < 0.0 ? 1 : 0;
      for (int j = j0; j < j1; ++j)
        for (int i = i0; i < i1; ++i) L.in[static_cast<std::size_t>(i + L.nx * j)] = v;
      return;
    }
    const int half_size = size / 2;
    classify_block(s, lo, h, z, i0, j0, half_size, L);
    classify_block(s, lo, h, z, i0 + half_size, j0, half_size, L);
    classify_block(s, lo, h, z, i0, j0 + half_size, half_size, L);
    classify_block(s, lo, h, z, i0 + half_size, j0 + half_size, half_size, L);
    return;
  }
  for (int j = j0; j < j1; ++j)
    for (int i = i0; i < i1; ++i)
      L.in[static_cast<std::size_t>(i + L.nx * j)] =
          s.local_field(Vec3(lo.x() + i * h, lo.y() + j * h, z)) < 0.0 ? 1 : 0;
}

Layer classify_layer(const Shape& s, const Vec3& lo, double h, int nx, int ny, int k) {
  Layer L;
  L.nx = nx;
  L.ny = ny;
  L.in.assign(static_cast<std::size_t>(nx) * ny, 0);
  int size = 1;
  while (size < std::max(nx, ny)) size *= 2;
  const double z = lo.z() + k * h;
  constexpr int kTop = 64;  // top-level block size: small enough that most blocks are decided at once
  for (int j = 0; j < ny; j += kTop)
    for (int i = 0; i < nx; i += kTop) classify_block(s, lo, h, z, i, j, std::min(kTop, size), L);
  return L;
}

// Surface point on the segment a (inside, f < 0) -> b (outside): Illinois regula falsi to
// ~1e-13 mm, then the crossing is on the surface to rounding.
Vec3 crossing(const Shape& s, const Vec3& a, const Vec3& b) {
  double t0 = 0.0, t1 = 1.0;
  double f0 = s.local_field(a), f1 = s.local_field(b);
  const Vec3 d = b - a;
  const double len = d.norm();
  int side = 0;
  for (int it = 0; it < 100; ++it) {
    double t = (f1 - f0) != 0.0 ? (t0 * f1 - t1 * f0) / (f1 - f0) : 0.5 * (t0 + t1);
    if (!(t > t0 && t < t1)) t = 0.5 * (t0 + t1);
    const double f = s.local_field(a + t * d);
    if (f == 0.0) return a + t * d;  // exactly on the surface (common for planar faces)
    if (f < 0.0) {
      t0 = t;
      f0 = f;
      if (side == -1) f1 *= 0.5;
      side = -1;
    } else {
      t1 = t;
      f1 = f;
      if (side == 1) f0 *= 0.5;
      side = 1;
    }
    if ((t1 - t0) * len < 1e-13) break;
  }
  return a + (std::abs(f0) < std::abs(f1) ? t0 : t1) * d;
}

Vec3 unit_normal(const Shape& s, const Vec3& q) {
  constexpr double d = 1e-6;  // central differences: truncation ~1e-12, rounding ~1e-10
  Vec3 g;
  for (int a = 0; a < 3; ++a) {
    Vec3 qp = q, qm = q;
    qp[a] += d;
    qm[a] -= d;
    g[a] = s.local_field(qp) - s.local_field(qm);
  }
  const double n = g.norm();
  return n > 0.0 ? Vec3(g / n) : Vec3::Zero();
}

struct Sums {
  double volume6 = 0.0;  // 6 x volume
  double area2 = 0.0;    // 2 x area
  Vec3 area_vector2 = Vec3::Zero();  // sum of (oriented) cross products: 0 for a closed surface
  std::size_t triangles = 0;
};

// The 7 lattice directions used by the Kuhn split (corner bits: x = 1, y = 2, z = 4).
int dir_code(int bits) { return bits - 1; }  // bits in 1..7

void tetra_measure(const Shape& shape, const Vec3& lo, double h, int nx, int ny, int nz, Sums& out) {
  std::vector<Sums> per_slab(static_cast<std::size_t>(std::max(nz - 1, 0)));
  tbb::parallel_for(tbb::blocked_range<int>(0, nz - 1), [&](const tbb::blocked_range<int>& range) {
    Layer below = classify_layer(shape, lo, h, nx, ny, range.begin());
    for (int k = range.begin(); k < range.end(); ++k) {
      Layer above = classify_layer(shape, lo, h, nx, ny, k + 1);
      Sums sums;
      // Crossing points keyed by (lower node, direction); cleared per slab.
      std::unordered_map<std::uint64_t, Vec3> cache;
      auto node_in = [&](int i, int j, int kk) {
        const Layer& L = kk == k ? below : above;
        return L.in[static_cast<std::size_t>(i + nx * j)] != 0;
      };
      auto node_pos = [&](int i, int j, int kk) { return Vec3(lo.x() + i * h, lo.y() + j * h, lo.z() + kk * h); };
      for (int j = 0; j + 1 < ny; ++j)
        for (int i = 0; i + 1 < nx; ++i) {
          bool corner_in[8];
          int count = 0;
          for (int c = 0; c < 8; ++c) {
            corner_in[c] = node_in(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
            count += corner_in[c];
          }
          if (count == 0 || count == 8) continue;
          auto edge_point = [&](int ca, int cb) {
            // Edge between cube corners ca < cb in the Kuhn split: cb - ca is a set of bits.
            const int lower = ca, bits = cb ^ ca;
            const int li = i + (lower & 1), lj = j + ((lower >> 1) & 1), lk = k + ((lower >> 2) & 1);
            const std::uint64_t key =
                ((static_cast<std::uint64_t>(lk - k) * static_cast<std::uint64_t>(ny) + static_cast<std::uint64_t>(lj)) *
                     static_cast<std::uint64_t>(nx) + static_cast<std::uint64_t>(li)) * 8u +
                static_cast<std::uint64_t>(dir_code(bits));
            auto it = cache.find(key);
            if (it != cache.end()) return it->second;
            const Vec3 pa = node_pos(i + (ca & 1), j + ((ca >> 1) & 1), k + ((ca >> 2) & 1));
            const Vec3 pb = node_pos(i + (cb & 1), j + ((cb >> 1) & 1), k + ((cb >> 2) & 1));
            const Vec3 p = corner_in[ca] ? crossing(shape, pa, pb) : crossing(shape, pb, pa);
            cache.emplace(key, p);
            return p;
          };
          static const int perms[6][3] = {{1, 2, 4}, {1, 4, 2}, {2, 1, 4}, {2, 4, 1}, {4, 1, 2}, {4, 2, 1}};
          for (const auto& perm : perms) {
            const int t[4] = {0, perm[0], perm[0] | perm[1], 7};  // increasing corner bit sets
            int ins[4], outs[4], ni = 0, no = 0;
            for (int v : t) {
              if (corner_in[v]) ins[ni++] = v;
              else outs[no++] = v;
            }
            if (ni == 0 || no == 0) continue;
            Vec3 cin = Vec3::Zero(), cout = Vec3::Zero();
            for (int a = 0; a < ni; ++a) cin += Vec3((ins[a] & 1), ((ins[a] >> 1) & 1), ((ins[a] >> 2) & 1));
            for (int a = 0; a < no; ++a) cout += Vec3((outs[a] & 1), ((outs[a] >> 1) & 1), ((outs[a] >> 2) & 1));
            const Vec3 outward = cout / no - cin / ni;
            auto ep = [&](int a, int b) { return a < b ? edge_point(a, b) : edge_point(b, a); };
            auto emit = [&](const Vec3& p0, const Vec3& p1, const Vec3& p2) {
              Vec3 n = (p1 - p0).cross(p2 - p0);
              Vec3 q1 = p1, q2 = p2;
              if (n.dot(outward) < 0.0) {
                std::swap(q1, q2);
                n = -n;
              }
              sums.volume6 += p0.dot(q1.cross(q2));
              sums.area_vector2 += n;
              // Area as the flux of the unit normal field N = grad f / |grad f| through the
              // triangle (N at the centroid): a tilted triangle contributes its projected
              // area, so skinny, tilted triangles with vertices on the surface do not inflate
              // the sum (Schwarz lantern), and the error is O(h^2) with a smooth coefficient.
              sums.area2 += n.dot(unit_normal(shape, (p0 + q1 + q2) / 3.0));
              ++sums.triangles;
            };
            if (ni == 1 || no == 1) {
              const int apex = ni == 1 ? ins[0] : outs[0];
              const int* others = ni == 1 ? outs : ins;
              emit(ep(apex, others[0]), ep(apex, others[1]), ep(apex, others[2]));
            } else {
              // Quad ins[0]-outs[0], ins[0]-outs[1], ins[1]-outs[1], ins[1]-outs[0] is a cycle.
              const Vec3 a = ep(ins[0], outs[0]), b = ep(ins[0], outs[1]), c = ep(ins[1], outs[1]),
                         d = ep(ins[1], outs[0]);
              emit(a, b, c);
              emit(a, c, d);
            }
          }
        }
      per_slab[static_cast<std::size_t>(k)] = sums;
      below = std::move(above);
    }
  });
  for (const Sums& s : per_slab) {
    out.volume6 += s.volume6;
    out.area2 += s.area2;
    out.area_vector2 += s.area_vector2;
    out.triangles += s.triangles;
  }
}

}  // namespace

SurfaceMeasure measure_surface(const Shape& shape, double h_mm) {
  if (!(h_mm > 0.0) || !std::isfinite(h_mm))
    throw InvalidParameter("measure_surface: h_mm must be > 0 (got " + num(h_mm) + ")");
  Stopwatch watch;
  const Eigen::AlignedBox3d box = shape.bounding_box_local();
  SurfaceMeasure m;
  for (int pass = 0; pass < 2; ++pass) {
    const double h = pass == 0 ? h_mm : 0.5 * h_mm;
    // Two nodes of padding beyond the box so every boundary node is outside. The lattice is
    // anchored at the box centre, and the centre of the box is the origin of divergence sums.
    int n[3];
    Vec3 lo;
    for (int a = 0; a < 3; ++a) {
      n[a] = static_cast<int>(std::ceil(box.sizes()[a] / h)) + 5;
      // Irrational-looking offsets keep lattice nodes off symmetry planes and axes of the
      // shape (nodes exactly on the surface at poles make the error term irregular in h).
      static const double kOffset[3] = {0.3183098862, 0.2718281828, 0.1414213562};
      lo[a] = box.center()[a] - 0.5 * (n[a] - 1) * h + kOffset[a] * h;
    }
    if (static_cast<double>(n[0]) * n[1] * n[2] > 4e8)
      throw InvalidParameter("measure_surface: h_mm = " + num(h_mm) + " needs more than 400 M lattice nodes");
    Sums sums;
    tetra_measure(shape, lo, h, n[0], n[1], n[2], sums);
    const double v = sums.volume6 / 6.0, a = sums.area2 / 2.0;
    if (pass == 0) {
      m.volume_mm3 = v;
      m.area_mm2 = a;
    } else {
      m.volume_half_mm3 = v;
      m.area_half_mm2 = a;
      m.triangles_half = sums.triangles;
      m.closure_residual_mm2 = 0.5 * sums.area_vector2.norm();
    }
  }
  m.volume_extrapolated_mm3 = (4.0 * m.volume_half_mm3 - m.volume_mm3) / 3.0;
  m.area_extrapolated_mm2 = (4.0 * m.area_half_mm2 - m.area_mm2) / 3.0;
  m.seconds = watch.seconds();
  return m;
}

DigitalTopology digital_topology(const Shape& shape, double h_mm) {
  if (!(h_mm > 0.0) || !std::isfinite(h_mm))
    throw InvalidParameter("digital_topology: h_mm must be > 0 (got " + num(h_mm) + ")");
  const Eigen::AlignedBox3d box = shape.bounding_box_local();
  int n[3];
  Vec3 lo;
  for (int a = 0; a < 3; ++a) {
    n[a] = static_cast<int>(std::ceil(box.sizes()[a] / h_mm)) + 5;
    lo[a] = box.center()[a] - 0.5 * (n[a] - 1) * h_mm;
  }
  const double total = static_cast<double>(n[0]) * n[1] * n[2];
  if (total > 2e8) throw InvalidParameter("digital_topology: h_mm = " + num(h_mm) + " needs more than 200 M voxels");
  const int nx = n[0], ny = n[1], nz = n[2];
  std::vector<std::uint8_t> occ(static_cast<std::size_t>(total), 0);
  tbb::parallel_for(tbb::blocked_range<int>(0, nz), [&](const tbb::blocked_range<int>& r) {
    for (int k = r.begin(); k < r.end(); ++k) {
      Layer L = classify_layer(shape, lo, h_mm, nx, ny, k);
      std::copy(L.in.begin(), L.in.end(), occ.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(k) * nx * ny));
    }
  });
  auto at = [&](int i, int j, int k) -> bool {
    if (i < 0 || j < 0 || k < 0 || i >= nx || j >= ny || k >= nz) return false;
    return occ[static_cast<std::size_t>(i) + static_cast<std::size_t>(nx) * (static_cast<std::size_t>(j) + static_cast<std::size_t>(ny) * k)] != 0;
  };
  // Cells of the cubical complex: lattice point (i, j, k) is the corner shared by voxels
  // (i-1..i, j-1..j, k-1..k). A cell belongs to the union when any voxel containing it is set.
  long long V = 0, E = 0, F = 0, C = 0;
  for (int k = 0; k <= nz; ++k)
    for (int j = 0; j <= ny; ++j)
      for (int i = 0; i <= nx; ++i) {
        bool any_v = false;
        for (int c = 0; c < 8 && !any_v; ++c) any_v = at(i - (c & 1), j - ((c >> 1) & 1), k - ((c >> 2) & 1));
        if (!any_v) continue;  // no cell starting here can be set either
        ++V;
        // Edges from (i,j,k) along +x: voxels (i, j-1..j, k-1..k).
        auto edge = [&](int ax) {
          for (int c = 0; c < 4; ++c) {
            int d[3] = {0, 0, 0};
            const int o1 = (ax + 1) % 3, o2 = (ax + 2) % 3;
            d[o1] = -(c & 1);
            d[o2] = -((c >> 1) & 1);
            if (at(i + d[0], j + d[1], k + d[2])) return true;
          }
          return false;
        };
        auto face = [&](int normal_ax) {
          for (int c = 0; c < 2; ++c) {
            int d[3] = {0, 0, 0};
            d[normal_ax] = -c;
            if (at(i + d[0], j + d[1], k + d[2])) return true;
          }
          return false;
        };
        for (int ax = 0; ax < 3; ++ax) {
          if (edge(ax)) ++E;
          if (face(ax)) ++F;
        }
        if (at(i, j, k)) ++C;
      }
  DigitalTopology t;
  t.euler_characteristic = V - E + F - C;
  // Components of the solid (26-connected) and of the background (6-connected).
  std::vector<int> label(occ.size(), 0);
  auto flood = [&](std::size_t seed, bool solid, int id) {
    std::deque<std::size_t> queue{seed};
    label[seed] = id;
    while (!queue.empty()) {
      const std::size_t idx = queue.front();
      queue.pop_front();
      const int i = static_cast<int>(idx % static_cast<std::size_t>(nx));
      const int j = static_cast<int>((idx / static_cast<std::size_t>(nx)) % static_cast<std::size_t>(ny));
      const int k = static_cast<int>(idx / (static_cast<std::size_t>(nx) * ny));
      for (int dk = -1; dk <= 1; ++dk)
        for (int dj = -1; dj <= 1; ++dj)
          for (int di = -1; di <= 1; ++di) {
            const int manhattan = std::abs(di) + std::abs(dj) + std::abs(dk);
            if (manhattan == 0 || (!solid && manhattan != 1)) continue;
            const int a = i + di, b = j + dj, c = k + dk;
            if (a < 0 || b < 0 || c < 0 || a >= nx || b >= ny || c >= nz) continue;
            const std::size_t nidx = static_cast<std::size_t>(a) + static_cast<std::size_t>(nx) * (static_cast<std::size_t>(b) + static_cast<std::size_t>(ny) * c);
            if ((occ[nidx] != 0) != solid || label[nidx] != 0) continue;
            label[nidx] = id;
            queue.push_back(nidx);
          }
    }
  };
  int solids = 0, backgrounds = 0;
  for (std::size_t idx = 0; idx < occ.size(); ++idx) {
    if (label[idx] != 0) continue;
    if (occ[idx]) flood(idx, true, ++solids + 0);
    else flood(idx, false, -(++backgrounds));
  }
  // Labels: solids positive, backgrounds negative (0 is "unvisited"). Voxel 0 is a padded
  // corner, always background, so it seeds the outer background.
  t.components = solids;
  t.cavities = backgrounds - 1;
  t.genus = (t.components == 1 && t.cavities == 0) ? static_cast<int>(1 - t.euler_characteristic) : -1;
  return t;
}

}  // namespace ctmesh::phantom
