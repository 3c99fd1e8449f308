#include "mc/marching_cubes.h"

#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "check/measures.h"
#include "core/errors.h"
#include "core/memory.h"
#include "core/timer.h"
#include "segment/components.h"

namespace ctmesh::mc {
namespace {

// ------------------------------------------------------------------ case table
//
// Corner c of a cube has offset (c & 1, (c >> 1) & 1, (c >> 2) & 1). Edges:
//   0..3  along x at (dy, dz) = (e & 1, e >> 1),
//   4..7  along y at (dx, dz) = ((e-4) & 1, (e-4) >> 1),
//   8..11 along z at (dx, dy) = ((e-8) & 1, (e-8) >> 1).
// The table is derived, not typed in: for each of the 256 configurations the segments on
// the six faces are traced (inside corners separated on ambiguous faces), chained into
// loops, and every loop is triangulated as a disk.

constexpr int kEdgeCorners[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3},
                                     {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};

int edge_of(int a, int b) {
  for (int e = 0; e < 12; ++e)
    if ((kEdgeCorners[e][0] == a && kEdgeCorners[e][1] == b) || (kEdgeCorners[e][0] == b && kEdgeCorners[e][1] == a))
      return e;
  return -1;
}

Eigen::Vector3d corner_pos(int c) { return {double(c & 1), double((c >> 1) & 1), double((c >> 2) & 1)}; }
Eigen::Vector3d edge_mid(int e) { return 0.5 * (corner_pos(kEdgeCorners[e][0]) + corner_pos(kEdgeCorners[e][1])); }

/// Faces of the cube: four corners counter-clockwise seen from outside.
std::array<std::array<int, 4>, 6> cube_faces() {
  std::array<std::array<int, 4>, 6> faces{};
  int f = 0;
  for (int axis = 0; axis < 3; ++axis) {
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;  // e_u x e_v = e_axis
    for (int side = 0; side < 2; ++side) {
      std::array<int, 4> q{};
      const int uv[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
      for (int k = 0; k < 4; ++k) q[k] = (side << axis) | (uv[k][0] << u) | (uv[k][1] << v);
      if (side == 0) std::swap(q[1], q[3]);  // outward normal is -e_axis: reverse the order
      faces[f++] = q;
    }
  }
  return faces;
}

struct CaseTable {
  std::array<std::uint8_t, 256> count{};                 ///< triangles per configuration
  std::array<std::array<std::int8_t, 36>, 256> edges{};  ///< 3 cube edges per triangle
  int max_triangles = 0;
  bool ok = true;  ///< every loop could be triangulated without a chord inside a cube face
};

double min_angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  auto ang = [](const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& r) {
    const Eigen::Vector3d u = q - p, w = r - p;
    return std::atan2(u.cross(w).norm(), u.dot(w));
  };
  return std::min({ang(a, b, c), ang(b, c, a), ang(c, a, b)});
}

CaseTable build_table() {
  CaseTable table;
  const auto faces = cube_faces();
  // Which cube faces contain each edge (two faces per edge).
  std::array<std::uint8_t, 12> edge_faces{};
  for (int f = 0; f < 6; ++f)
    for (int k = 0; k < 4; ++k) edge_faces[edge_of(faces[f][k], faces[f][(k + 1) % 4])] |= std::uint8_t(1u << f);

  for (int config = 0; config < 256; ++config) {
    auto inside = [&](int c) { return (config >> c) & 1; };
    std::array<int, 12> next;
    next.fill(-1);
    for (const auto& q : faces) {
      int crossings = 0;
      for (int k = 0; k < 4; ++k) crossings += inside(q[k]) != inside(q[(k + 1) % 4]);
      for (int k = 0; k < 4; ++k) {
        // A segment runs from the entering edge (q[k-1] out, q[k] in) along the run of
        // inside corners to the exiting edge; on an ambiguous face every inside corner is its
        // own run, which separates the two diagonal inside corners.
        const int prev = q[(k + 3) % 4], cur = q[k];
        if (!(inside(cur) && !inside(prev))) continue;
        int m = k;
        while (inside(q[(m + 1) % 4]) && crossings == 2) m = (m + 1) % 4;
        next[edge_of(prev, cur)] = edge_of(q[m], q[(m + 1) % 4]);
      }
    }
    // Chain the segments into loops and triangulate each loop.
    std::array<bool, 12> used{};
    int ntri = 0;
    for (int start = 0; start < 12; ++start) {
      if (next[start] < 0 || used[start]) continue;
      std::vector<int> loop;
      for (int e = start; !used[e]; e = next[e]) {
        used[e] = true;
        loop.push_back(e);
      }
      const int n = static_cast<int>(loop.size());
      // Chord (a, b) allowed unless a and b lie on a common cube face (it could then be the
      // chord or segment of the neighbouring cube too, and the edge would have four triangles).
      auto chord_ok = [&](int a, int b) {
        if ((a + 1) % n == b || (b + 1) % n == a) return true;
        return (edge_faces[loop[a]] & edge_faces[loop[b]]) == 0;
      };
      // Triangulation maximising the smallest angle at the midpoint geometry (O(n^3) DP).
      std::vector<std::vector<double>> best(n, std::vector<double>(n, -1.0));
      std::vector<std::vector<int>> split(n, std::vector<int>(n, -1));
      for (int len = 2; len < n; ++len)
        for (int i = 0; i + len < n; ++i) {
          const int j = i + len;
          if (!chord_ok(i, j)) continue;
          for (int k = i + 1; k < j; ++k) {
            const double left = (k == i + 1) ? 10.0 : best[i][k];
            const double right = (j == k + 1) ? 10.0 : best[k][j];
            if (left < 0 || right < 0) continue;
            const double q = std::min({left, right, min_angle(edge_mid(loop[i]), edge_mid(loop[k]), edge_mid(loop[j]))});
            if (q > best[i][j]) {
              best[i][j] = q;
              split[i][j] = k;
            }
          }
        }
      if (best[0][n - 1] < 0) {
        table.ok = false;
        continue;
      }
      std::vector<std::pair<int, int>> stack{{0, n - 1}};
      while (!stack.empty()) {
        const auto [i, j] = stack.back();
        stack.pop_back();
        if (j - i < 2) continue;
        const int k = split[i][j];
        auto& out = table.edges[config];
        out[3 * ntri] = std::int8_t(loop[i]);
        out[3 * ntri + 1] = std::int8_t(loop[k]);
        out[3 * ntri + 2] = std::int8_t(loop[j]);
        ++ntri;
        stack.push_back({i, k});
        stack.push_back({k, j});
      }
    }
    table.count[config] = std::uint8_t(ntri);
    table.max_triangles = std::max(table.max_triangles, ntri);
  }
  // Orientation: with only corner 0 inside, the triangle must face away from corner 0.
  const auto& t = table.edges[1];
  const Eigen::Vector3d a = edge_mid(t[0]), b = edge_mid(t[1]), c = edge_mid(t[2]);
  if ((b - a).cross(c - a).dot(a + b + c) < 0)
    for (auto& row : table.edges)
      for (int k = 0; k < 36; k += 3) std::swap(row[k + 1], row[k + 2]);
  return table;
}

const CaseTable& case_table() {
  static const CaseTable table = build_table();
  return table;
}

// ------------------------------------------------------------------ extraction

/// Samples of one slice plane, padded: (i, j) in [-1, nx] x [-1, ny] stored at (i+1) + PX (j+1).
struct Source {
  int nx, ny, nz;
  const float* values = nullptr;        // grey volume or null
  const std::uint8_t* labels = nullptr; // mask or null
  float iso = 0.5f;
  bool midpoints = false;
  double t_clamp = 1e-3;

  bool inside(std::size_t idx) const { return values ? values[idx] >= iso : labels[idx] != 0; }
  /// Interpolation parameter from sample a (inside or not) to sample b, both real.
  double t(std::size_t a, std::size_t b) const {
    if (midpoints) return 0.5;
    const double va = values[a], vb = values[b];
    const double t = (double(iso) - va) / (vb - va);
    return std::clamp(t, t_clamp, 1.0 - t_clamp);
  }
};

constexpr std::int32_t kNone = std::numeric_limits<std::int32_t>::min();

struct Slab {
  int k0 = 0, k1 = 0;  // padded layers [k0, k1): cube between padded slices k and k+1
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<std::int32_t, 3>> triangles;  // >= 0 local id; < 0: -(id+1) in the next slab
};

class Extractor {
 public:
  Extractor(const Source& src, const Grid& grid) : s_(src), g_(grid) {
    PX = s_.nx + 2;
    PY = s_.ny + 2;
    PZ = s_.nz + 2;
    // Padded slice positions: true slice positions plus one step outside each end.
    zpos_.resize(static_cast<std::size_t>(PZ));
    const auto& z = g_.slice_z_mm;
    const double fallback = std::min(g_.spacing_x_mm, g_.spacing_y_mm);
    const double lo = s_.nz > 1 ? z[1] - z[0] : fallback;
    const double hi = s_.nz > 1 ? z[s_.nz - 1] - z[s_.nz - 2] : fallback;
    zpos_[0] = z[0] - lo;
    for (int k = 0; k < s_.nz; ++k) zpos_[static_cast<std::size_t>(k + 1)] = z[static_cast<std::size_t>(k)];
    zpos_[static_cast<std::size_t>(PZ - 1)] = z[static_cast<std::size_t>(s_.nz - 1)] + hi;
  }

  void run(Slab& slab) const {
    const std::size_t plane = std::size_t(PX) * PY;
    std::vector<std::uint8_t> in_lo(plane), in_hi(plane);
    const std::size_t nxe = std::size_t(PX - 1) * PY, nye = std::size_t(PX) * (PY - 1);
    std::vector<std::int32_t> x_lo(nxe), y_lo(nye), x_hi(nxe), y_hi(nye), zid(plane);
    std::int32_t counter = 0;
    // Padded slice index p in [0, PZ): real slice p - 1.
    inside_plane(slab.k0, in_lo);
    inplane_vertices(slab.k0, in_lo, x_lo, y_lo, &slab.vertices, counter);
    for (int p = slab.k0; p < slab.k1; ++p) {
      inside_plane(p + 1, in_hi);
      if (p + 1 < slab.k1) {
        inplane_vertices(p + 1, in_hi, x_hi, y_hi, &slab.vertices, counter);
      } else {
        // The top plane belongs to the next slab, which numbers it first, in this same order.
        std::int32_t foreign = 0;
        inplane_vertices(p + 1, in_hi, x_hi, y_hi, nullptr, foreign);
        for (auto& v : x_hi)
          if (v != kNone) v = -(v + 1);
        for (auto& v : y_hi)
          if (v != kNone) v = -(v + 1);
      }
      z_vertices(p, in_lo, in_hi, zid, slab.vertices, counter);
      cubes(in_lo, in_hi, x_lo, y_lo, x_hi, y_hi, zid, slab.triangles);
      std::swap(in_lo, in_hi);
      std::swap(x_lo, x_hi);
      std::swap(y_lo, y_hi);
    }
  }

  int padded_slices() const { return PZ; }

 private:
  std::size_t real_index(int pi, int pj, int pk) const {
    return std::size_t(pi - 1) + std::size_t(s_.nx) * (std::size_t(pj - 1) + std::size_t(s_.ny) * std::size_t(pk - 1));
  }
  bool real(int pi, int pj, int pk) const {
    return pi >= 1 && pi <= s_.nx && pj >= 1 && pj <= s_.ny && pk >= 1 && pk <= s_.nz;
  }

  void inside_plane(int pk, std::vector<std::uint8_t>& in) const {
    std::fill(in.begin(), in.end(), 0);
    if (pk < 1 || pk > s_.nz) return;
    const std::size_t base = std::size_t(s_.nx) * s_.ny * std::size_t(pk - 1);
    for (int j = 0; j < s_.ny; ++j) {
      std::uint8_t* row = in.data() + std::size_t(j + 1) * PX + 1;
      const std::size_t r = base + std::size_t(j) * s_.nx;
      if (s_.values) {
        const float* v = s_.values + r;
        const float iso = s_.iso;
        for (int i = 0; i < s_.nx; ++i) row[i] = v[i] >= iso;
      } else {
        const std::uint8_t* l = s_.labels + r;
        for (int i = 0; i < s_.nx; ++i) row[i] = l[i] != 0;
      }
    }
  }

  double t_between(int pi0, int pj0, int pk0, int pi1, int pj1, int pk1) const {
    if (!real(pi0, pj0, pk0) || !real(pi1, pj1, pk1)) return 0.5;  // edge to the padding: midpoint
    return s_.t(real_index(pi0, pj0, pk0), real_index(pi1, pj1, pk1));
  }

  /// In-plane edge vertices of padded slice pk, numbered row by row: x-edges of row j, then
  /// y-edges from row j to j+1. With `out` null only the ids are assigned.
  void inplane_vertices(int pk, const std::vector<std::uint8_t>& in, std::vector<std::int32_t>& xid,
                        std::vector<std::int32_t>& yid, std::vector<Eigen::Vector3d>* out, std::int32_t& counter) const {
    std::fill(xid.begin(), xid.end(), kNone);
    std::fill(yid.begin(), yid.end(), kNone);
    if (pk < 1 || pk > s_.nz) return;  // padding plane: all outside
    const double z = zpos_[std::size_t(pk)];
    const double sx = g_.spacing_x_mm, sy = g_.spacing_y_mm;
    for (int pj = 0; pj < PY; ++pj) {
      const std::uint8_t* row = in.data() + std::size_t(pj) * PX;
      for (int pi = 0; pi + 1 < PX; ++pi) {
        if (row[pi] == row[pi + 1]) continue;
        xid[std::size_t(pj) * (PX - 1) + pi] = counter++;
        if (out) {
          const double t = t_between(pi, pj, pk, pi + 1, pj, pk);
          out->emplace_back((pi - 1 + t) * sx, (pj - 1) * sy, z);
        }
      }
      if (pj + 1 == PY) break;
      const std::uint8_t* up = row + PX;
      for (int pi = 0; pi < PX; ++pi) {
        if (row[pi] == up[pi]) continue;
        yid[std::size_t(pj) * PX + pi] = counter++;
        if (out) {
          const double t = t_between(pi, pj, pk, pi, pj + 1, pk);
          out->emplace_back((pi - 1) * sx, (pj - 1 + t) * sy, z);
        }
      }
    }
  }

  void z_vertices(int pk, const std::vector<std::uint8_t>& lo, const std::vector<std::uint8_t>& hi,
                  std::vector<std::int32_t>& zid, std::vector<Eigen::Vector3d>& out, std::int32_t& counter) const {
    const double z0 = zpos_[std::size_t(pk)], z1 = zpos_[std::size_t(pk + 1)];
    const double sx = g_.spacing_x_mm, sy = g_.spacing_y_mm;
    for (int pj = 0; pj < PY; ++pj) {
      const std::size_t r = std::size_t(pj) * PX;
      for (int pi = 0; pi < PX; ++pi) {
        if (lo[r + pi] == hi[r + pi]) {
          zid[r + pi] = kNone;
          continue;
        }
        zid[r + pi] = counter++;
        const double t = t_between(pi, pj, pk, pi, pj, pk + 1);
        out.emplace_back((pi - 1) * sx, (pj - 1) * sy, z0 + t * (z1 - z0));
      }
    }
  }

  void cubes(const std::vector<std::uint8_t>& lo, const std::vector<std::uint8_t>& hi,
             const std::vector<std::int32_t>& x_lo, const std::vector<std::int32_t>& y_lo,
             const std::vector<std::int32_t>& x_hi, const std::vector<std::int32_t>& y_hi,
             const std::vector<std::int32_t>& zid, std::vector<std::array<std::int32_t, 3>>& tris) const {
    const CaseTable& table = case_table();
    for (int pj = 0; pj + 1 < PY; ++pj) {
      const std::uint8_t* l0 = lo.data() + std::size_t(pj) * PX;
      const std::uint8_t* l1 = l0 + PX;
      const std::uint8_t* h0 = hi.data() + std::size_t(pj) * PX;
      const std::uint8_t* h1 = h0 + PX;
      // Corner bits of the left face of the first cube; slide along i.
      unsigned left = unsigned(l0[0]) | unsigned(l1[0]) << 2 | unsigned(h0[0]) << 4 | unsigned(h1[0]) << 6;
      for (int pi = 0; pi + 1 < PX; ++pi) {
        const unsigned right =
            unsigned(l0[pi + 1]) | unsigned(l1[pi + 1]) << 2 | unsigned(h0[pi + 1]) << 4 | unsigned(h1[pi + 1]) << 6;
        const unsigned config = left | right << 1;
        left = right;
        if (config == 0 || config == 255) continue;
        // Vertex id of each cube edge (see the edge numbering above).
        std::int32_t id[12];
        const std::size_t xr0 = std::size_t(pj) * (PX - 1) + pi, xr1 = xr0 + (PX - 1);
        const std::size_t yr = std::size_t(pj) * PX + pi;
        const std::size_t zr0 = std::size_t(pj) * PX + pi, zr1 = zr0 + PX;
        id[0] = x_lo[xr0];
        id[1] = x_lo[xr1];
        id[2] = x_hi[xr0];
        id[3] = x_hi[xr1];
        id[4] = y_lo[yr];
        id[5] = y_lo[yr + 1];
        id[6] = y_hi[yr];
        id[7] = y_hi[yr + 1];
        id[8] = zid[zr0];
        id[9] = zid[zr0 + 1];
        id[10] = zid[zr1];
        id[11] = zid[zr1 + 1];
        const auto& e = table.edges[config];
        for (int t = 0, n = table.count[config]; t < n; ++t)
          tris.push_back({id[e[3 * t]], id[e[3 * t + 1]], id[e[3 * t + 2]]});
      }
    }
  }

  const Source& s_;
  const Grid& g_;
  int PX = 0, PY = 0, PZ = 0;
  std::vector<double> zpos_;
};

TriangleMesh extract(const Source& src, const Grid& grid) {
  const CaseTable& table = case_table();
  if (!table.ok) throw std::logic_error("marching_cubes: case table has a loop without a valid triangulation");
  Extractor ex(src, grid);
  const int layers = ex.padded_slices() - 1;  // cube layers
  // Enough slabs to balance two to eight threads, each thick enough that the duplicated id pass
  // over its top plane is cheap.
  const int slabs = std::max(1, std::min(layers / 4, 32));
  std::vector<Slab> parts(static_cast<std::size_t>(slabs));
  for (int s = 0; s < slabs; ++s) {
    parts[std::size_t(s)].k0 = int(std::int64_t(layers) * s / slabs);
    parts[std::size_t(s)].k1 = int(std::int64_t(layers) * (s + 1) / slabs);
  }
  tbb::parallel_for(0, slabs, [&](int s) { ex.run(parts[std::size_t(s)]); });

  std::vector<std::size_t> offset(std::size_t(slabs) + 1, 0);
  std::size_t ntri = 0;
  for (int s = 0; s < slabs; ++s) {
    offset[std::size_t(s) + 1] = offset[std::size_t(s)] + parts[std::size_t(s)].vertices.size();
    ntri += parts[std::size_t(s)].triangles.size();
  }
  if (offset.back() > std::size_t(std::numeric_limits<int>::max()))
    throw InvalidInput("marching_cubes: the surface has more than 2^31 vertices");
  TriangleMesh mesh;
  check_allocation(saturating_mul(offset.back(), sizeof(Eigen::Vector3d)), "marching_cubes: vertex array");
  check_allocation(saturating_mul(ntri, sizeof(std::array<int, 3>)), "marching_cubes: triangle array");
  mesh.vertices.resize(offset.back());
  mesh.triangles.resize(ntri);
  std::vector<std::size_t> tri_offset(std::size_t(slabs) + 1, 0);
  for (int s = 0; s < slabs; ++s) tri_offset[std::size_t(s) + 1] = tri_offset[std::size_t(s)] + parts[std::size_t(s)].triangles.size();
  tbb::parallel_for(0, slabs, [&](int s) {
    const Slab& p = parts[std::size_t(s)];
    std::copy(p.vertices.begin(), p.vertices.end(), mesh.vertices.begin() + std::ptrdiff_t(offset[std::size_t(s)]));
    const std::int64_t own = std::int64_t(offset[std::size_t(s)]), next = std::int64_t(offset[std::size_t(s) + 1]);
    for (std::size_t t = 0; t < p.triangles.size(); ++t) {
      auto& out = mesh.triangles[tri_offset[std::size_t(s)] + t];
      for (int c = 0; c < 3; ++c) {
        const std::int32_t v = p.triangles[t][c];
        out[c] = int(v >= 0 ? own + v : next + (-std::int64_t(v) - 1));
      }
    }
  });
  return mesh;
}

/// Drops small components / keeps the largest; removes unreferenced vertices.
void filter_components(TriangleMesh& mesh, const McParams& params, McReport& report) {
  const check::Components comp = check::face_components(mesh);
  report.components = comp.count;
  report.components_kept = comp.count;
  if (comp.count == 0 || (!params.keep_largest_component && params.min_component_volume_mm3 <= 0.0)) return;
  const Eigen::Vector3d origin = check::bounding_box(mesh).centre_mm();
  std::vector<double> volume(std::size_t(comp.count), 0.0);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    volume[std::size_t(comp.face_component[f])] +=
        check::signed_volume_term_mm3(mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]], origin);
  }
  std::vector<char> keep(std::size_t(comp.count), 1);
  for (int c = 0; c < comp.count; ++c)
    if (std::abs(volume[std::size_t(c)]) < params.min_component_volume_mm3) keep[std::size_t(c)] = 0;
  if (params.keep_largest_component) {
    int best = -1;
    for (int c = 0; c < comp.count; ++c)
      if (keep[std::size_t(c)] && (best < 0 || volume[std::size_t(c)] > volume[std::size_t(best)])) best = c;
    for (int c = 0; c < comp.count; ++c) keep[std::size_t(c)] = c == best;
  }
  TriangleMesh out;
  std::vector<int> remap(mesh.vertices.size(), -1);
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    if (!keep[std::size_t(comp.face_component[f])]) {
      ++report.triangles_dropped;
      continue;
    }
    std::array<int, 3> t = mesh.triangles[f];
    for (int& v : t) {
      if (remap[std::size_t(v)] < 0) {
        remap[std::size_t(v)] = int(out.vertices.size());
        out.vertices.push_back(mesh.vertices[std::size_t(v)]);
      }
      v = remap[std::size_t(v)];
    }
    out.triangles.push_back(t);
  }
  report.components_kept = int(std::count(keep.begin(), keep.end(), 1));
  report.components_dropped = comp.count - report.components_kept;
  mesh = std::move(out);
}

McResult finish(TriangleMesh mesh, const McParams& params, McReport report, const Stopwatch& total) {
  filter_components(mesh, params, report);
  report.vertices = mesh.vertices.size();
  report.triangles = mesh.triangles.size();
  report.area_mm2 = check::surface_area_mm2(mesh);
  report.volume_mm3 = check::signed_volume_mm3(mesh);
  double min_area = mesh.triangles.empty() ? 0.0 : std::numeric_limits<double>::infinity();
  for (const auto& t : mesh.triangles)
    min_area = std::min(min_area, check::triangle_area(mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]));
  report.min_triangle_area_mm2 = min_area;
  report.seconds = total.seconds();
  return {std::move(mesh), report};
}

}  // namespace

void McParams::validate() const {
  if (!std::isfinite(threshold)) throw InvalidParameter("McParams.threshold must be finite, got " + std::to_string(threshold));
  if (!(min_component_volume_mm3 >= 0.0) || !std::isfinite(min_component_volume_mm3))
    throw InvalidParameter("McParams.min_component_volume_mm3 must be finite and >= 0, got " +
                           std::to_string(min_component_volume_mm3));
  if (!(t_clamp > 0.0 && t_clamp <= 0.1))
    throw InvalidParameter("McParams.t_clamp must be in (0, 0.1], got " + std::to_string(t_clamp));
  if (mode != Mode::grey && mode != Mode::binary) throw InvalidParameter("McParams.mode is not grey or binary");
}

McResult marching_cubes(const Volume& volume, const McParams& params) {
  params.validate();
  volume.validate();
  const Stopwatch total;
  Source src{volume.grid.nx, volume.grid.ny, volume.grid.nz};
  src.values = volume.values.data();
  // Inside is value >= threshold, tested in float as the samples are stored.
  src.iso = static_cast<float>(params.threshold);
  if (static_cast<double>(src.iso) < params.threshold) src.iso = std::nextafter(src.iso, std::numeric_limits<float>::infinity());
  src.midpoints = params.mode == McParams::Mode::binary;
  src.t_clamp = params.t_clamp;
  McReport report;
  report.voxels = volume.grid.voxel_count();
  report.binary = src.midpoints;
  report.threshold = params.threshold;
  const Stopwatch sw;
  TriangleMesh mesh = extract(src, volume.grid);
  report.extract_seconds = sw.seconds();
  report.mvoxel_per_second = report.extract_seconds > 0 ? double(report.voxels) / report.extract_seconds / 1e6 : 0.0;
  return finish(std::move(mesh), params, report, total);
}

McResult marching_cubes(const Mask& mask, const McParams& params) {
  params.validate();
  mask.grid.validate("marching_cubes mask grid");
  if (mask.labels.size() != mask.grid.voxel_count())
    throw InvalidInput("marching_cubes: mask has " + std::to_string(mask.labels.size()) + " labels for " +
                       std::to_string(mask.grid.voxel_count()) + " voxels");
  const Stopwatch total;
  Source src{mask.grid.nx, mask.grid.ny, mask.grid.nz};
  src.labels = mask.labels.data();
  src.midpoints = true;
  McReport report;
  report.voxels = mask.grid.voxel_count();
  report.binary = true;
  report.threshold = 0.5;
  const Stopwatch sw;
  TriangleMesh mesh = extract(src, mask.grid);
  report.extract_seconds = sw.seconds();
  report.mvoxel_per_second = report.extract_seconds > 0 ? double(report.voxels) / report.extract_seconds / 1e6 : 0.0;
  return finish(std::move(mesh), params, report, total);
}

McResult marching_cubes_within(const Volume& volume, const Mask& region, int margin_voxels, const McParams& params) {
  params.validate();
  volume.validate();
  if (margin_voxels < 1) throw InvalidParameter("marching_cubes_within: margin_voxels must be >= 1");
  const Grid& g = volume.grid;
  if (region.grid.nx != g.nx || region.grid.ny != g.ny || region.grid.nz != g.nz ||
      region.labels.size() != g.voxel_count())
    throw InvalidInput("marching_cubes_within: the region's grid differs from the volume's");
  // Dilate the region by a (2m+1)^3 box, separably (one pass per axis, each a running window).
  std::vector<std::uint8_t> a(region.labels.size()), b(region.labels.size());
  for (std::size_t i = 0; i < a.size(); ++i) a[i] = region.labels[i] != 0;
  const int n[3] = {g.nx, g.ny, g.nz};
  const std::size_t stride[3] = {1, static_cast<std::size_t>(g.nx), static_cast<std::size_t>(g.nx) * g.ny};
  for (int axis = 0; axis < 3; ++axis) {
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    for (int jv = 0; jv < n[v]; ++jv)
      for (int ju = 0; ju < n[u]; ++ju) {
        const std::size_t base = ju * stride[u] + jv * stride[v];
        int count = 0;  // labelled samples in the window [t - m, t + m]
        for (int t = 0; t < std::min(margin_voxels, n[axis]); ++t) count += a[base + t * stride[axis]];
        for (int t = 0; t < n[axis]; ++t) {
          if (t + margin_voxels < n[axis]) count += a[base + (t + margin_voxels) * stride[axis]];
          if (t - margin_voxels - 1 >= 0) count -= a[base + (t - margin_voxels - 1) * stride[axis]];
          b[base + t * stride[axis]] = count > 0;
        }
      }
    std::swap(a, b);
  }
  Volume restricted = volume;
  const float below = std::nextafter(static_cast<float>(params.threshold), -std::numeric_limits<float>::infinity());
  for (std::size_t i = 0; i < a.size(); ++i)
    if (!a[i]) restricted.values[i] = std::min(restricted.values[i], below);
  // Bone of the margin that is not connected to the region (6-connected above the threshold,
  // MC's foreground rule) is another structure's edge, not the region's surface: drop it too.
  Mask above;
  above.grid = g;
  above.labels.resize(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) above.labels[i] = restricted.values[i] > params.threshold ? 1 : 0;
  const segment::Components comp = segment::label_components(above, segment::Connectivity::six);
  std::vector<std::uint8_t> touches(comp.count() + 1, 0);  // component has a voxel of the region
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i)
        if (region.labels[g.index(i, j, k)] != 0) touches[static_cast<std::size_t>(comp.at(i, j, k))] = 1;
  touches[0] = 0;
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i)
        if (!touches[static_cast<std::size_t>(comp.at(i, j, k))]) {
          float& x = restricted.values[g.index(i, j, k)];
          x = std::min(x, below);
        }
  return marching_cubes(restricted, params);
}

nlohmann::json to_json(const McReport& r) {
  return {{"voxels", r.voxels},
          {"vertices", r.vertices},
          {"triangles", r.triangles},
          {"components", r.components},
          {"components_kept", r.components_kept},
          {"components_dropped", r.components_dropped},
          {"triangles_dropped", r.triangles_dropped},
          {"area_mm2", r.area_mm2},
          {"volume_mm3", r.volume_mm3},
          {"min_triangle_area_mm2", r.min_triangle_area_mm2},
          {"extract_seconds", r.extract_seconds},
          {"seconds", r.seconds},
          {"mvoxel_per_second", r.mvoxel_per_second},
          {"binary", r.binary},
          {"threshold", r.threshold}};
}

}  // namespace ctmesh::mc
