// Edges are grouped per lowest endpoint: every vertex sorts the handful of edges that
// start at it, so the whole build is linear and each vertex is independent (parallel).
#include "check/edge_table.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <numeric>

namespace ctmesh::check::detail {

bool face_is_valid(const std::array<int, 3>& t, std::size_t vertex_count) {
  for (int i : t)
    if (i < 0 || static_cast<std::size_t>(i) >= vertex_count) return false;
  return t[0] != t[1] && t[1] != t[2] && t[0] != t[2];
}

namespace {

struct Spoke {
  int w;      // other endpoint, > v
  int face;
  int fwd;    // 1 when the face has v -> w
  bool operator<(const Spoke& o) const { return w != o.w ? w < o.w : face < o.face; }
};

// Collects the spokes {v, w}, w > v, of the faces around v.
void gather_spokes(const TriangleMesh& mesh, const EdgeTable& t, int v, std::vector<Spoke>& out) {
  out.clear();
  for (int k = t.vf_offset[v]; k < t.vf_offset[v + 1]; ++k) {
    const int f = t.vf_faces[k];
    const auto& tri = mesh.triangles[f];
    const int i = tri[0] == v ? 0 : (tri[1] == v ? 1 : 2);
    const int n = tri[(i + 1) % 3], p = tri[(i + 2) % 3];
    if (n > v) out.push_back({n, f, 1});
    if (p > v) out.push_back({p, f, 0});
  }
  std::sort(out.begin(), out.end());
}

}  // namespace

void build_vertex_faces(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face,
                        std::vector<int>& offset, std::vector<int>& faces) {
  const int nv = static_cast<int>(mesh.vertices.size());
  const int nf = static_cast<int>(mesh.triangles.size());
  offset.assign(nv + 1, 0);
  for (int f = 0; f < nf; ++f)
    if (use_face[f])
      for (int i : mesh.triangles[f]) ++offset[i + 1];
  std::partial_sum(offset.begin(), offset.end(), offset.begin());
  faces.resize(offset[nv]);
  std::vector<int> fill(offset.begin(), offset.end() - 1);
  for (int f = 0; f < nf; ++f)
    if (use_face[f])
      for (int i : mesh.triangles[f]) faces[fill[i]++] = f;
}

EdgeTable build_edge_table(const TriangleMesh& mesh, const std::vector<std::uint8_t>& use_face) {
  EdgeTable t;
  const int nv = static_cast<int>(mesh.vertices.size());
  build_vertex_faces(mesh, use_face, t.vf_offset, t.vf_faces);

  // Pass 1: number of distinct edges and of incidences starting at each vertex.
  std::vector<int> edge_count(nv + 1, 0), inc_count(nv + 1, 0);
  tbb::parallel_for(tbb::blocked_range<int>(0, nv, 4096), [&](const tbb::blocked_range<int>& r) {
    std::vector<Spoke> spokes;
    for (int v = r.begin(); v < r.end(); ++v) {
      gather_spokes(mesh, t, v, spokes);
      int e = 0;
      for (std::size_t k = 0; k < spokes.size(); ++k)
        if (k == 0 || spokes[k].w != spokes[k - 1].w) ++e;
      edge_count[v + 1] = e;
      inc_count[v + 1] = static_cast<int>(spokes.size());
    }
  });
  std::partial_sum(edge_count.begin(), edge_count.end(), edge_count.begin());
  std::partial_sum(inc_count.begin(), inc_count.end(), inc_count.begin());
  t.edges.resize(edge_count[nv]);
  t.edge_faces.resize(inc_count[nv]);
  t.edge_forward.resize(inc_count[nv]);
  t.vertex_edge_offset = edge_count;

  // Pass 2: fill.
  tbb::parallel_for(tbb::blocked_range<int>(0, nv, 4096), [&](const tbb::blocked_range<int>& r) {
    std::vector<Spoke> spokes;
    for (int v = r.begin(); v < r.end(); ++v) {
      gather_spokes(mesh, t, v, spokes);
      int e = edge_count[v] - 1, inc = inc_count[v];
      for (std::size_t k = 0; k < spokes.size(); ++k) {
        if (k == 0 || spokes[k].w != spokes[k - 1].w) {
          ++e;
          t.edges[e] = Edge{v, spokes[k].w, inc, 0, 0};
        }
        Edge& edge = t.edges[e];
        ++edge.count;
        edge.forward += spokes[k].fwd;
        t.edge_faces[inc] = spokes[k].face;
        t.edge_forward[inc] = static_cast<std::uint8_t>(spokes[k].fwd);
        ++inc;
      }
    }
  });
  return t;
}

UnionFind::UnionFind(int n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0); }

int UnionFind::find(int x) {
  while (parent_[x] != x) {
    parent_[x] = parent_[parent_[x]];
    x = parent_[x];
  }
  return x;
}

void UnionFind::unite(int x, int y) {
  x = find(x);
  y = find(y);
  if (x == y) return;
  if (x < y) std::swap(x, y);
  parent_[x] = y;  // the lower index becomes the root
}

int UnionFind::labels(std::vector<int>& out) {
  const int n = static_cast<int>(parent_.size());
  out.assign(n, -1);
  int count = 0;
  std::vector<int> root_label(n, -1);
  for (int i = 0; i < n; ++i) {
    const int r = find(i);
    if (root_label[r] < 0) root_label[r] = count++;
    out[i] = root_label[r];
  }
  return count;
}

}  // namespace ctmesh::check::detail
