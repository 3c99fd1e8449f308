// Topology in linear time. Duplicate faces are detected first and left out of the edge
// analysis, so that a duplicated triangle is reported once, as a duplicate, instead of also
// turning its three edges non-manifold. A vertex is non-manifold when the faces around it
// split into several groups connected through edges containing it (its link is disconnected);
// edges with three or more faces still connect, so a fin is reported as a non-manifold edge
// and not again as non-manifold vertices.
#include "check/topology.h"

#include "check/edge_table.h"
#include "check/predicates.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstdint>
#include <utility>

namespace ctmesh::check {

namespace {

Eigen::Vector3d centroid(const TriangleMesh& m, int f) {
  const auto& t = m.triangles[f];
  return (m.vertices[t[0]] + m.vertices[t[1]] + m.vertices[t[2]]) / 3.0;
}

std::array<int, 3> sorted(std::array<int, 3> t) {
  std::sort(t.begin(), t.end());
  return t;
}

}  // namespace

TopologyReport topology(const TriangleMesh& mesh, const TopologyParams& params) {
  return detail::topology(mesh, params, nullptr);
}

int genus_sum(const TopologyReport& report, int* without) {
  int genus = 0, none = 0;
  for (const auto& c : report.component_info) {
    if (c.genus)
      genus += *c.genus;
    else
      ++none;
  }
  if (without) *without = none;
  return genus;
}

TopologyReport detail::topology(const TriangleMesh& mesh, const TopologyParams& params,
                                std::vector<std::uint8_t>* kept_out) {
  params.validate();
  const std::size_t kmax = params.max_examples;
  TopologyReport rep;
  const int nv = static_cast<int>(mesh.vertices.size());
  const int nf = static_cast<int>(mesh.triangles.size());
  rep.vertex_count = mesh.vertices.size();
  rep.face_count = mesh.triangles.size();

  // 1. Index validity.
  std::vector<std::uint8_t> valid(nf, 0);
  for (int f = 0; f < nf; ++f) {
    const auto& t = mesh.triangles[f];
    bool in_range = true;
    for (int i : t) in_range = in_range && i >= 0 && i < nv;
    if (!in_range) {
      rep.out_of_range_faces.add(Location{{f, -1}, {-1, -1}, Eigen::Vector3d::Zero()}, kmax);
    } else if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
      rep.repeated_index_faces.add(Location{{f, -1}, {t[0] == t[1] || t[0] == t[2] ? t[0] : t[1], -1}, centroid(mesh, f)}, kmax);
    } else {
      valid[f] = 1;
    }
  }

  // 2. Duplicates: an earlier valid face with the same vertex set, found among the faces of
  // the lowest vertex.
  std::vector<int> original(nf, -1);
  {
    std::vector<int> off, faces;
    detail::build_vertex_faces(mesh, valid, off, faces);
    tbb::parallel_for(tbb::blocked_range<int>(0, nf, 8192), [&](const tbb::blocked_range<int>& r) {
      for (int f = r.begin(); f < r.end(); ++f) {
        if (!valid[f]) continue;
        const auto s = sorted(mesh.triangles[f]);
        for (int k = off[s[0]]; k < off[s[0] + 1]; ++k) {
          const int g = faces[k];
          if (g >= f) break;
          if (sorted(mesh.triangles[g]) == s) {
            original[f] = g;
            break;
          }
        }
      }
    });
  }
  std::vector<std::uint8_t> kept(valid);
  for (int f = 0; f < nf; ++f)
    if (original[f] >= 0) {
      kept[f] = 0;
      rep.duplicate_faces.add(Location{{f, original[f]}, {-1, -1}, centroid(mesh, f)}, kmax);
    }

  // 3. Edges.
  const detail::EdgeTable table = detail::build_edge_table(mesh, kept);
  rep.edge_count = table.edges.size();

  // 4. Components (union–find over kept faces; duplicates join their original).
  detail::UnionFind uf(nf);
  for (const auto& e : table.edges)
    for (int k = 1; k < e.count; ++k) uf.unite(table.edge_faces[e.begin], table.edge_faces[e.begin + k]);
  for (int f = 0; f < nf; ++f)
    if (original[f] >= 0) uf.unite(f, original[f]);
  rep.components.count = uf.labels(rep.components.face_component);
  const auto& comp = rep.components.face_component;
  rep.component_info.assign(rep.components.count, ComponentInfo{});
  for (int f = nf - 1; f >= 0; --f) rep.component_info[comp[f]].first_face = f;

  // 5. Edge classification, in edge order (sorted by endpoints).
  for (const auto& e : table.edges) {
    const int f0 = table.edge_faces[e.begin];
    auto& ci = rep.component_info[comp[f0]];
    ++ci.edges;
    const Eigen::Vector3d mid = 0.5 * (mesh.vertices[e.a] + mesh.vertices[e.b]);
    const int f1 = e.count > 1 ? table.edge_faces[e.begin + 1] : -1;
    const Location where{{f0, f1}, {e.a, e.b}, mid};
    if (e.count == 1) {
      rep.boundary_edges.add(where, kmax);
      ++ci.boundary_edges;
    } else if (e.count >= 3) {
      rep.non_manifold_edges.add(where, kmax);
      ++ci.non_manifold_edges;
    } else if (e.forward != 1) {
      rep.inconsistent_edges.add(where, kmax);
      ++ci.inconsistent_edges;
    }
  }

  // 6. Vertices: fans, references, per-component vertex counts.
  std::vector<std::uint8_t> non_manifold(nv, 0);
  tbb::parallel_for(tbb::blocked_range<int>(0, nv, 4096), [&](const tbb::blocked_range<int>& r) {
    std::vector<std::pair<int, int>> spokes;  // (other vertex, local face index)
    std::vector<int> parent;
    for (int v = r.begin(); v < r.end(); ++v) {
      const int b = table.vf_offset[v], k = table.vf_offset[v + 1] - b;
      if (k <= 1) continue;
      spokes.clear();
      for (int i = 0; i < k; ++i)
        for (int w : mesh.triangles[table.vf_faces[b + i]])
          if (w != v) spokes.emplace_back(w, i);
      const int groups = detail::count_fans(spokes, k, parent);
      non_manifold[v] = groups > 1;
    }
  });
  std::vector<int> comps;
  for (int v = 0; v < nv; ++v) {
    const int b = table.vf_offset[v], e = table.vf_offset[v + 1];
    if (b == e) {
      // No valid face uses v (a duplicate's vertices are those of its original, which is kept).
      rep.unreferenced_vertices.add(Location{{-1, -1}, {v, -1}, mesh.vertices[v]}, kmax);
      continue;
    }
    comps.clear();
    for (int k = b; k < e; ++k) comps.push_back(comp[table.vf_faces[k]]);
    std::sort(comps.begin(), comps.end());
    comps.erase(std::unique(comps.begin(), comps.end()), comps.end());
    for (int c : comps) {
      ++rep.component_info[c].vertices;
      if (non_manifold[v]) ++rep.component_info[c].non_manifold_vertices;
    }
    if (non_manifold[v]) rep.non_manifold_vertices.add(Location{{table.vf_faces[b], -1}, {v, -1}, mesh.vertices[v]}, kmax);
  }

  // 7. Per-component faces, area and volume (about the bbox centre of the mesh).
  const Eigen::Vector3d origin = bounding_box(mesh).centre_mm();
  for (int f = 0; f < nf; ++f) {
    if (!kept[f]) continue;
    auto& ci = rep.component_info[comp[f]];
    const auto& t = mesh.triangles[f];
    const auto &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
    ++ci.faces;
    ci.area_mm2 += triangle_area(a, b, c);
    ci.signed_volume_mm3 += signed_volume_term_mm3(a, b, c, origin);
  }
  long long chi = 0;
  for (auto& ci : rep.component_info) {
    ci.euler_characteristic = ci.vertices - ci.edges + ci.faces;
    chi += ci.euler_characteristic;
    if (ci.faces > 0 && ci.closed() && ci.manifold() && ci.oriented() && ci.euler_characteristic % 2 == 0 &&
        ci.euler_characteristic <= 2)
      ci.genus = (2 - ci.euler_characteristic) / 2;
  }
  rep.euler_characteristic = static_cast<int>(chi);

  // 8. Holes: chain the boundary half-edges (in their faces' direction) into loops.
  std::vector<detail::BoundaryHalfEdge> rim;
  for (const auto& e : table.edges)
    if (e.count == 1)
      rim.push_back(table.edge_forward[e.begin] ? detail::BoundaryHalfEdge{e.a, e.b, table.edge_faces[e.begin]}
                                                : detail::BoundaryHalfEdge{e.b, e.a, table.edge_faces[e.begin]});
  detail::chain_boundary_loops(rim, mesh.vertices, kmax, rep.holes, rep.t_junctions);
  if (kept_out) *kept_out = std::move(kept);
  return rep;
}

namespace detail {

int count_fans(std::vector<std::pair<int, int>>& spokes, int k, std::vector<int>& parent) {
  std::sort(spokes.begin(), spokes.end());
  parent.resize(static_cast<std::size_t>(k));
  for (int i = 0; i < k; ++i) parent[static_cast<std::size_t>(i)] = i;
  auto find = [&parent](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  int groups = k;
  for (std::size_t s = 1; s < spokes.size(); ++s)
    if (spokes[s].first == spokes[s - 1].first) {
      const int x = find(spokes[s].second), y = find(spokes[s - 1].second);
      if (x != y) {
        parent[x] = y;
        --groups;
      }
    }
  return groups;
}

void chain_boundary_loops(const std::vector<BoundaryHalfEdge>& rim, const std::vector<Eigen::Vector3d>& positions,
                          std::size_t max_examples, std::vector<Hole>& holes, Finding& t_junctions) {
  const std::size_t kmax = max_examples;
  if (!rim.empty()) {
    std::vector<int> order(rim.size());
    for (std::size_t i = 0; i < rim.size(); ++i) order[i] = static_cast<int>(i);
    std::sort(order.begin(), order.end(), [&rim](int x, int y) { return rim[x].from < rim[y].from; });
    std::vector<std::uint8_t> used(rim.size(), 0);
    auto next_from = [&](int v) -> int {
      auto it = std::lower_bound(order.begin(), order.end(), v, [&rim](int h, int key) { return rim[h].from < key; });
      for (; it != order.end() && rim[*it].from == v; ++it)
        if (!used[*it]) return *it;
      return -1;
    };
    for (std::size_t start = 0; start < rim.size(); ++start) {
      if (used[start]) continue;
      Hole hole;
      hole.first_vertex = rim[start].from;
      hole.position_mm = positions[hole.first_vertex];
      int h = static_cast<int>(start);
      std::vector<int> loop;
      while (h >= 0) {
        used[h] = 1;
        loop.push_back(h);
        hole.vertices.push_back(rim[h].from);
        ++hole.edges;
        hole.perimeter_mm += (positions[rim[h].to] - positions[rim[h].from]).norm();
        if (rim[h].to == hole.first_vertex) break;
        h = next_from(rim[h].to);
      }
      holes.push_back(hole);
      // T-junctions: a loop vertex strictly inside another edge of the same loop (exact test).
      if (loop.size() <= 2000) {
        for (int hv : loop) {
          const int v = rim[hv].from;
          const Eigen::Vector3d& p = positions[v];
          for (int he : loop) {
            const int a = rim[he].from, b = rim[he].to;
            if (a == v || b == v) continue;
            const Eigen::Vector3d &pa = positions[a], &pb = positions[b];
            if (!p.allFinite() || !pa.allFinite() || !pb.allFinite() || !collinear(pa, pb, p)) continue;
            const double t = (p - pa).dot(pb - pa);
            if (t > 0 && t < (pb - pa).squaredNorm() && p != pa && p != pb) {
              t_junctions.add(Location{{rim[he].face, -1}, {v, a}, p}, kmax);
              break;
            }
          }
        }
      }
    }
  }
}

}  // namespace detail

}  // namespace ctmesh::check
