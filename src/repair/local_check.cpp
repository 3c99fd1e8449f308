// LocalCheck: what check::topology() and check_mesh()'s degenerate test find, re-tested only
// where the mesh changed. The findings are assembled in the order of topology() (faces and
// vertices by index, edges by their sorted ends, holes chained from the boundary edges in that
// order by the same loop), so that the fixers, which act on them in order, do the same.
#include "repair/local_check.h"

#include "check/measures.h"
#include "check/predicates.h"
#include "check/self_intersections.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <numeric>

namespace ctmesh::repair::detail {

namespace {

std::array<int, 3> sorted(std::array<int, 3> t) {
  std::sort(t.begin(), t.end());
  return t;
}

// The faces' new indices after the faces marked in `dead` were compacted away (-1: removed).
void renumber_after_removal(std::vector<int>& new_index, const std::vector<std::uint8_t>& dead) {
  std::vector<int> compact(dead.size(), -1);
  int next = 0;
  for (std::size_t f = 0; f < dead.size(); ++f)
    if (!dead[f]) compact[f] = next++;
  for (int& j : new_index)
    if (j >= 0) j = static_cast<std::size_t>(j) < compact.size() ? compact[j] : -1;
}

struct Spoke {
  int w, face, forward;  // forward: the face has the edge's lower end -> its higher end
  bool operator<(const Spoke& o) const { return w != o.w ? w < o.w : face < o.face; }
};

}  // namespace

void LocalCheck::faces_removed(const std::vector<std::uint8_t>& dead) {
  if (valid_) renumber_after_removal(new_index_, dead);
}

std::optional<check::CheckReport> LocalCheck::update(const TriangleMesh& mesh) {
  using check::Location;
  const int nv = static_cast<int>(mesh.vertices.size());
  const int nf = static_cast<int>(mesh.triangles.size());
  const auto& T = mesh.triangles;
  const auto& P = mesh.vertices;
  const bool fresh = !valid_ || nv < static_cast<int>(vertices_.size());
  valid_ = false;  // until this update succeeds

  // Faces now -> faces at the last update.
  std::vector<int> old_of(nf, -1);
  if (!fresh)
    for (std::size_t i = 0; i < new_index_.size(); ++i)
      if (new_index_[i] >= 0 && new_index_[i] < nf) old_of[new_index_[i]] = static_cast<int>(i);
  // Topology-dirty vertices (their faces changed) and moved ones (their coordinates changed).
  std::vector<std::uint8_t> dirty(nv, fresh ? 1 : 0), moved(nv, fresh ? 1 : 0);
  if (!fresh) {
    for (std::size_t i = 0; i < new_index_.size(); ++i)
      if (new_index_[i] < 0)
        for (int v : faces_[i]) dirty[v] = 1;
    const int nv0 = static_cast<int>(vertices_.size());
    for (int v = 0; v < nv; ++v)
      moved[v] = v >= nv0 || std::memcmp(P[v].data(), vertices_[v].data(), 3 * sizeof(double)) != 0;
  }
  for (int v = 0; v < nv; ++v)
    if (moved[v] && !P[v].allFinite()) return std::nullopt;
  std::vector<std::uint8_t> changed(nf, 0);
  for (int f = 0; f < nf; ++f) {
    const auto& t = T[f];
    for (int v : t)
      if (v < 0 || v >= nv) return std::nullopt;
    const int i = old_of[f];
    if (fresh || i < 0 || faces_[i] != t) {
      changed[f] = 1;
      for (int v : t) dirty[v] = 1;
      if (i >= 0)
        for (int v : faces_[i]) dirty[v] = 1;
    }
  }

  // Per face: repeated index, degenerate (tested again where the face or a vertex changed).
  std::vector<std::uint8_t> repeated(nf, 0), degenerate(nf, 0);
  retested_ = 0;
  for (int f = 0; f < nf; ++f) {
    const auto& t = T[f];
    const int i = old_of[f];
    if (!changed[f] && !moved[t[0]] && !moved[t[1]] && !moved[t[2]]) {
      repeated[f] = repeated_[i];
      degenerate[f] = degenerate_[i];
      continue;
    }
    ++retested_;
    repeated[f] = t[0] == t[1] || t[1] == t[2] || t[0] == t[2];
    if (repeated[f]) continue;
    const auto &a = P[t[0]], &b = P[t[1]], &c = P[t[2]];
    degenerate[f] = check::radius_ratio(a, b, c) < params_.degenerate_radius_ratio ||
                    check::triangle_area(a, b, c) < params_.degenerate_area_mm2 ||
                    check::min_angle_deg(a, b, c) < params_.degenerate_min_angle_deg;
  }
  std::vector<std::uint8_t> valid(nf);
  for (int f = 0; f < nf; ++f) valid[f] = !repeated[f];
  // The valid faces of the dirty vertices, in increasing order (the vertex-face incidence of
  // check::detail::build_vertex_faces() for those vertices only: slot = the dirty vertex's rank).
  std::vector<int> slot(nv, -1), off, vf;
  int slots = 0;
  for (int v = 0; v < nv; ++v)
    if (dirty[v]) slot[v] = slots++;
  off.assign(slots + 1, 0);
  for (int f = 0; f < nf; ++f)
    if (valid[f])
      for (int v : T[f])
        if (slot[v] >= 0) ++off[slot[v] + 1];
  std::partial_sum(off.begin(), off.end(), off.begin());
  vf.resize(off[slots]);
  {
    std::vector<int> fill(off.begin(), off.end() - 1);
    for (int f = 0; f < nf; ++f)
      if (valid[f])
        for (int v : T[f])
          if (slot[v] >= 0) vf[fill[slot[v]]++] = f;
  }
  const auto first = [&](int v) { return off[slot[v]]; };
  const auto last = [&](int v) { return off[slot[v] + 1]; };

  // A duplicate face involves a changed one (the faces of a vertex keep their order otherwise).
  for (int f = 0; f < nf; ++f) {
    if (!changed[f] || !valid[f]) continue;
    const auto s = sorted(T[f]);
    for (int k = first(s[0]); k < last(s[0]); ++k)
      if (vf[k] != f && sorted(T[vf[k]]) == s) return std::nullopt;
  }

  // Vertices: fans of the dirty ones (topology()'s rule: more than one edge-connected fan); a
  // clean one keeps its verdict and its first face, renumbered.
  if (fresh) non_manifold_vertex_.assign(nv, -1);
  non_manifold_vertex_.resize(nv, -1);
  for (int v = 0; v < nv; ++v)
    if (!dirty[v] && non_manifold_vertex_[v] >= 0) non_manifold_vertex_[v] = new_index_[non_manifold_vertex_[v]];
  {
    std::vector<std::pair<int, int>> spokes;
    std::vector<int> parent;
    for (int v = 0; v < nv; ++v) {
      if (!dirty[v]) continue;
      const int b = first(v), k = last(v) - b;
      non_manifold_vertex_[v] = -1;
      if (k <= 1) continue;
      spokes.clear();
      for (int i = 0; i < k; ++i)
        for (int w : T[vf[b + i]])
          if (w != v) spokes.emplace_back(w, i);
      const int groups = check::detail::count_fans(spokes, k, parent);
      if (groups > 1) non_manifold_vertex_[v] = vf[b];
    }
  }

  // Edges: the records at clean ends are carried over (their faces renumbered), those at a dirty
  // end are classified again from the faces around it.
  std::map<std::pair<int, int>, EdgeRecord> edges;
  if (!fresh)
    for (const auto& [e, rec] : edges_) {
      if (e.first >= nv || e.second >= nv || dirty[e.first] || dirty[e.second]) continue;
      EdgeRecord r = rec;
      r.f0 = new_index_[r.f0];
      if (r.f1 >= 0) r.f1 = new_index_[r.f1];
      edges.emplace_hint(edges.end(), e, r);
    }
  {
    std::vector<Spoke> spokes;
    for (int v = 0; v < nv; ++v) {
      if (!dirty[v]) continue;
      spokes.clear();
      for (int k = first(v); k < last(v); ++k) {
        const int f = vf[k];
        const auto& t = T[f];
        const int i = t[0] == v ? 0 : (t[1] == v ? 1 : 2);
        const int n = t[(i + 1) % 3], p = t[(i + 2) % 3];  // the face has v -> n and p -> v
        if (n > v || !dirty[n]) spokes.push_back({n, f, n > v ? 1 : 0});
        if (p > v || !dirty[p]) spokes.push_back({p, f, p > v ? 0 : 1});
      }
      std::sort(spokes.begin(), spokes.end());
      for (std::size_t s = 0; s < spokes.size();) {
        std::size_t e = s;
        int forward = 0;
        while (e < spokes.size() && spokes[e].w == spokes[s].w) forward += spokes[e++].forward;
        const int count = static_cast<int>(e - s);
        EdgeRecord r;
        r.f0 = spokes[s].face;
        r.f1 = count > 1 ? spokes[s + 1].face : -1;
        r.forward = forward;
        r.kind = count == 1 ? 1 : (count >= 3 ? 2 : (forward != 1 ? 3 : 0));
        if (r.kind != 0) edges[{std::min(v, spokes[s].w), std::max(v, spokes[s].w)}] = r;
        s = e;
      }
    }
  }

  check::CheckReport rep;
  check::TopologyReport& topo = rep.topology;
  const std::size_t kmax = std::numeric_limits<std::size_t>::max();
  topo.vertex_count = mesh.vertices.size();
  topo.face_count = mesh.triangles.size();
  for (int f = 0; f < nf; ++f)
    if (repeated[f]) {
      const auto& t = T[f];
      topo.repeated_index_faces.add(
          Location{{f, -1}, {t[0] == t[1] || t[0] == t[2] ? t[0] : t[1], -1}, (P[t[0]] + P[t[1]] + P[t[2]]) / 3.0}, kmax);
    }
  for (const auto& [e, r] : edges) {
    const Location where{{r.f0, r.f1}, {e.first, e.second}, 0.5 * (P[e.first] + P[e.second])};
    if (r.kind == 1)
      topo.boundary_edges.add(where, kmax);
    else if (r.kind == 2)
      topo.non_manifold_edges.add(where, kmax);
    else
      topo.inconsistent_edges.add(where, kmax);
  }
  for (int v = 0; v < nv; ++v)
    if (non_manifold_vertex_[v] >= 0)
      topo.non_manifold_vertices.add(Location{{non_manifold_vertex_[v], -1}, {v, -1}, P[v]}, kmax);
  for (int f = 0; f < nf; ++f)
    if (degenerate[f]) {
      const auto& t = T[f];
      rep.degenerate_faces.add(Location{{f, -1}, {-1, -1}, (P[t[0]] + P[t[1]] + P[t[2]]) / 3.0}, kmax);
    }

  // Holes: the boundary half-edges (in their faces' direction) chained into loops, as topology() does.
  std::vector<check::detail::BoundaryHalfEdge> rim;
  for (const auto& [e, r] : edges)
    if (r.kind == 1)
      rim.push_back(r.forward ? check::detail::BoundaryHalfEdge{e.first, e.second, r.f0}
                              : check::detail::BoundaryHalfEdge{e.second, e.first, r.f0});
  check::detail::chain_boundary_loops(rim, P, kmax, topo.holes, topo.t_junctions);

  faces_ = T;
  vertices_ = P;
  new_index_.resize(nf);
  std::iota(new_index_.begin(), new_index_.end(), 0);
  repeated_ = std::move(repeated);
  degenerate_ = std::move(degenerate);
  edges_ = std::move(edges);
  valid_ = true;
  return rep;
}

LocalIntersections::LocalIntersections(const check::CheckParams& p) {
  params_.near_fold_deg = p.near_fold_deg;
  params_.near_contact_mm = p.near_contact_mm;
  params_.near_contact_rel = p.near_contact_rel;
  params_.max_examples = std::numeric_limits<std::size_t>::max();
}

void LocalIntersections::store(const TriangleMesh& mesh, const check::SelfIntersectionReport& report) {
  faces_ = mesh.triangles;
  vertices_ = mesh.vertices;
  new_index_.resize(faces_.size());
  std::iota(new_index_.begin(), new_index_.end(), 0);
  report_ = report;
  valid_ = true;
}

void LocalIntersections::faces_removed(const std::vector<std::uint8_t>& dead) {
  if (valid_) renumber_after_removal(new_index_, dead);
}

std::optional<check::SelfIntersectionReport> LocalIntersections::update(const TriangleMesh& mesh) {
  const int nv = static_cast<int>(mesh.vertices.size());
  const int nf = static_cast<int>(mesh.triangles.size());
  if (!valid_ || nv < static_cast<int>(vertices_.size())) return std::nullopt;
  std::vector<int> old_of(nf, -1);
  for (std::size_t i = 0; i < new_index_.size(); ++i)
    if (new_index_[i] >= 0 && new_index_[i] < nf) old_of[new_index_[i]] = static_cast<int>(i);
  const int nv0 = static_cast<int>(vertices_.size());
  std::vector<std::uint8_t> moved(nv, 0);
  for (int v = 0; v < nv; ++v)
    moved[v] = v >= nv0 || std::memcmp(mesh.vertices[v].data(), vertices_[v].data(), 3 * sizeof(double)) != 0;
  // A face changed: new, other indices, or a vertex moved (its pairs are tested again).
  std::vector<std::uint8_t> changed(nf, 0);
  int count = 0;
  for (int f = 0; f < nf; ++f) {
    const auto& t = mesh.triangles[f];
    const int i = old_of[f];
    bool c = i < 0 || faces_[i] != t;
    for (int v : t) c = c || v < 0 || v >= nv || moved[v];
    changed[f] = c;
    count += c;
  }
  if (count > nf / 4) return std::nullopt;
  check::SelfIntersectionReport fresh =
      check::detail::self_intersections_of_changed(mesh, changed, params_, check::detail::FaceRule::kCheckMesh);
  if (fresh.near_contact_distance_mm != report_.near_contact_distance_mm) return std::nullopt;
  // The stored pairs of unchanged faces, renumbered (the numbering keeps the order), merged with
  // the changed faces' pairs in the order of the whole test (by face pair).
  check::SelfIntersectionReport out;
  out.near_contact_distance_mm = fresh.near_contact_distance_mm;
  const auto merge = [&](const check::Finding& old, const check::Finding& now, check::Finding& to) {
    std::vector<check::Location> kept;
    for (check::Location loc : old.examples) {
      const int f = new_index_[loc.faces[0]], g = new_index_[loc.faces[1]];
      if (f < 0 || g < 0 || changed[f] || changed[g]) continue;
      loc.faces = {f, g};
      kept.push_back(loc);
    }
    std::size_t i = 0, j = 0;
    while (i < kept.size() || j < now.examples.size()) {
      const bool take_old = j == now.examples.size() || (i < kept.size() && kept[i].faces < now.examples[j].faces);
      to.add(take_old ? kept[i++] : now.examples[j++], params_.max_examples);
    }
  };
  merge(report_.intersecting_pairs, fresh.intersecting_pairs, out.intersecting_pairs);
  merge(report_.near_folds, fresh.near_folds, out.near_folds);
  merge(report_.near_contacts, fresh.near_contacts, out.near_contacts);
  std::vector<int> involved;
  for (const auto& loc : out.intersecting_pairs.examples) involved.insert(involved.end(), loc.faces.begin(), loc.faces.end());
  std::sort(involved.begin(), involved.end());
  out.faces_involved = static_cast<std::size_t>(std::unique(involved.begin(), involved.end()) - involved.begin());
  out.candidate_pairs = fresh.candidate_pairs;
  out.faces_tested = fresh.faces_tested;
  store(mesh, out);
  return out;
}

}  // namespace ctmesh::repair::detail
