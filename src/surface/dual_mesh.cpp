#include "surface/dual_mesh.h"

#include "core/errors.h"
#include "core/timer.h"
#include "surface/internal.h"

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

namespace ctmesh::surface {

void ConnectivityParams::validate() const {
  auto fail = [](const char* field, double v, const char* range) {
    std::ostringstream s;
    s << "ConnectivityParams." << field << " = " << v << " is outside " << range;
    throw InvalidParameter(s.str());
  };
  if (label_neighbours < 1) fail("label_neighbours", label_neighbours, "[1, inf)");
  if (max_repair_rounds < 0) fail("max_repair_rounds", max_repair_rounds, "[0, inf)");
  if (small_cluster_vertices < 1) fail("small_cluster_vertices", small_cluster_vertices, "[1, inf)");
  if (!(fold_cos >= -1 && fold_cos <= 1)) fail("fold_cos", fold_cos, "[-1, 1]");
}

namespace {

/// Adjacency of the carrier: unique edges, face→edge map, vertex→neighbours (CSR).
struct Carrier {
  const TriangleMesh* mesh = nullptr;
  std::vector<Eigen::Vector3d> normal;          ///< area-weighted unit vertex normals
  std::vector<std::array<int, 2>> edges;        ///< a < b
  std::vector<std::array<int, 3>> face_edges;   ///< edge of (f0,f1), (f1,f2), (f2,f0)
  std::vector<int> nb_start, nb;                ///< CSR neighbours
  std::vector<double> mean_edge;                ///< mean incident edge length per vertex
};

Carrier build_carrier(const TriangleMesh& m) {
  Carrier c;
  c.mesh = &m;
  const int nv = static_cast<int>(m.vertices.size());
  const std::size_t nf = m.triangles.size();
  if (nf == 0) throw InvalidInput("dual_mesh: the carrier mesh is empty");
  struct He {
    int a, b;
    std::size_t f;
    int k;
  };
  std::vector<He> he;
  he.reserve(3 * nf);
  c.normal.assign(static_cast<std::size_t>(nv), Eigen::Vector3d::Zero());
  for (std::size_t f = 0; f < nf; ++f) {
    const auto& t = m.triangles[f];
    for (int k = 0; k < 3; ++k)
      if (t[static_cast<std::size_t>(k)] < 0 || t[static_cast<std::size_t>(k)] >= nv)
        throw InvalidInput("dual_mesh: carrier triangle " + std::to_string(f) + " has an out-of-range vertex index");
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2])
      throw InvalidInput("dual_mesh: carrier triangle " + std::to_string(f) + " repeats a vertex");
    const Eigen::Vector3d n = (m.vertices[static_cast<std::size_t>(t[1])] - m.vertices[static_cast<std::size_t>(t[0])])
                                  .cross(m.vertices[static_cast<std::size_t>(t[2])] - m.vertices[static_cast<std::size_t>(t[0])]);
    for (int k = 0; k < 3; ++k) {
      c.normal[static_cast<std::size_t>(t[static_cast<std::size_t>(k)])] += n;
      const int a = t[static_cast<std::size_t>(k)], b = t[static_cast<std::size_t>((k + 1) % 3)];
      he.push_back({std::min(a, b), std::max(a, b), f, k});
    }
  }
  for (auto& n : c.normal) n = n.norm() > 0 ? n.normalized() : Eigen::Vector3d::UnitZ();
  std::sort(he.begin(), he.end(), [](const He& x, const He& y) {
    return x.a != y.a ? x.a < y.a : (x.b != y.b ? x.b < y.b : x.f < y.f);
  });
  c.face_edges.assign(nf, {-1, -1, -1});
  for (std::size_t i = 0; i < he.size();) {
    std::size_t j = i;
    while (j < he.size() && he[j].a == he[i].a && he[j].b == he[i].b) ++j;
    if (j - i != 2)
      throw InvalidInput("dual_mesh: the carrier is not a closed edge-manifold mesh (edge " + std::to_string(he[i].a) +
                         "-" + std::to_string(he[i].b) + " has " + std::to_string(j - i) + " triangles)");
    const int e = static_cast<int>(c.edges.size());
    c.edges.push_back({he[i].a, he[i].b});
    for (std::size_t q = i; q < j; ++q) c.face_edges[he[q].f][static_cast<std::size_t>(he[q].k)] = e;
    i = j;
  }
  std::vector<int> deg(static_cast<std::size_t>(nv) + 1, 0);
  for (const auto& e : c.edges) {
    ++deg[static_cast<std::size_t>(e[0])];
    ++deg[static_cast<std::size_t>(e[1])];
  }
  c.nb_start.assign(static_cast<std::size_t>(nv) + 1, 0);
  for (int v = 0; v < nv; ++v) c.nb_start[static_cast<std::size_t>(v) + 1] = c.nb_start[static_cast<std::size_t>(v)] + deg[static_cast<std::size_t>(v)];
  c.nb.assign(static_cast<std::size_t>(c.nb_start.back()), -1);
  std::vector<int> fill(c.nb_start.begin(), c.nb_start.end() - 1);
  c.mean_edge.assign(static_cast<std::size_t>(nv), 0.0);
  for (const auto& e : c.edges) {
    c.nb[static_cast<std::size_t>(fill[static_cast<std::size_t>(e[0])]++)] = e[1];
    c.nb[static_cast<std::size_t>(fill[static_cast<std::size_t>(e[1])]++)] = e[0];
    const double l = (m.vertices[static_cast<std::size_t>(e[0])] - m.vertices[static_cast<std::size_t>(e[1])]).norm();
    c.mean_edge[static_cast<std::size_t>(e[0])] += l;
    c.mean_edge[static_cast<std::size_t>(e[1])] += l;
  }
  for (int v = 0; v < nv; ++v)
    if (deg[static_cast<std::size_t>(v)] > 0) c.mean_edge[static_cast<std::size_t>(v)] /= deg[static_cast<std::size_t>(v)];
  return c;
}

std::uint64_t pair_key(int a, int b) {
  if (a > b) std::swap(a, b);
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) | static_cast<std::uint32_t>(b);
}

struct TripleHash {
  std::size_t operator()(const std::array<int, 3>& t) const {
    std::uint64_t h = static_cast<std::uint32_t>(t[0]);
    h = h * 0x9E3779B97F4A7C15ull ^ static_cast<std::uint32_t>(t[1]);
    h = h * 0x9E3779B97F4A7C15ull ^ static_cast<std::uint32_t>(t[2]);
    return static_cast<std::size_t>(h ^ (h >> 29));
  }
};

int find_root(std::vector<int>& parent, int x) {
  while (parent[static_cast<std::size_t>(x)] != x) {
    parent[static_cast<std::size_t>(x)] = parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(x)])];
    x = parent[static_cast<std::size_t>(x)];
  }
  return x;
}

/// The labelling state and the operations of §9.2–9.3.
class Partition {
 public:
  Partition(const detail::CoverSolver& solver, const Carrier& carrier, const ConnectivityParams& params,
            std::vector<Sphere> spheres)
      : solver_(solver), k_(carrier), p_(params), spheres_(std::move(spheres)),
        vertex_index_(k_.mesh->vertices) {
    alive_.assign(spheres_.size(), 1);
    for (const auto& s : spheres_)
      if (s.centre_index >= 0) used_centres_.insert(s.centre_index);
    rebuild_centre_index();
    label_.assign(k_.mesh->vertices.size(), -1);
    relabel_all();
  }

  std::vector<Sphere>& spheres() { return spheres_; }
  const std::vector<int>& labels() const { return label_; }
  std::size_t removed() const { return removed_; }

  /// Nearest normal-compatible centre (or power distance) among the label_neighbours nearest.
  int best_label(int v, std::vector<std::size_t>& idx, std::vector<double>& d2) const {
    const Eigen::Vector3d& x = k_.mesh->vertices[static_cast<std::size_t>(v)];
    centre_index_->knn(x, static_cast<std::size_t>(p_.label_neighbours), idx, d2);
    int best = -1;
    double best_score = std::numeric_limits<double>::infinity();
    for (std::size_t q = 0; q < idx.size(); ++q) {
      const int s = centre_ids_[idx[q]];
      if (spheres_[static_cast<std::size_t>(s)].normal.dot(k_.normal[static_cast<std::size_t>(v)]) <= 0) continue;
      const double r = spheres_[static_cast<std::size_t>(s)].radius_mm;
      const double score = p_.use_power_distance ? d2[q] - r * r : d2[q];
      if (score < best_score) {
        best_score = score;
        best = s;
      }
    }
    if (best < 0 && !idx.empty()) best = centre_ids_[idx[0]];
    return best;
  }

  void relabel_all() {
    const std::size_t nv = label_.size();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nv), [&](const tbb::blocked_range<std::size_t>& r) {
      std::vector<std::size_t> idx;
      std::vector<double> d2;
      for (std::size_t v = r.begin(); v != r.end(); ++v) label_[v] = best_label(static_cast<int>(v), idx, d2);
    });
  }

  void relabel_near(const Eigen::Vector3d& c, double radius) {
    std::vector<std::pair<std::size_t, double>> hits;
    vertex_index_.radius(c, radius, hits);
    std::vector<std::size_t> idx;
    std::vector<double> d2;
    for (const auto& h : hits) label_[h.first] = best_label(static_cast<int>(h.first), idx, d2);
  }

  /// §9.2 cleanup: keep per label the component holding the vertex nearest its centre;
  /// relabel the rest by majority of labelled neighbours. Returns vertices left unlabelled.
  std::vector<int> cleanup() {
    const int nv = static_cast<int>(label_.size());
    std::vector<int> comp(static_cast<std::size_t>(nv), -1);
    std::vector<int> stack;
    int ncomp = 0;
    for (int v = 0; v < nv; ++v) {
      if (comp[static_cast<std::size_t>(v)] >= 0 || label_[static_cast<std::size_t>(v)] < 0) continue;
      const int l = label_[static_cast<std::size_t>(v)];
      comp[static_cast<std::size_t>(v)] = ncomp;
      stack.assign(1, v);
      while (!stack.empty()) {
        const int x = stack.back();
        stack.pop_back();
        for (int q = k_.nb_start[static_cast<std::size_t>(x)]; q < k_.nb_start[static_cast<std::size_t>(x) + 1]; ++q) {
          const int y = k_.nb[static_cast<std::size_t>(q)];
          if (comp[static_cast<std::size_t>(y)] < 0 && label_[static_cast<std::size_t>(y)] == l) {
            comp[static_cast<std::size_t>(y)] = ncomp;
            stack.push_back(y);
          }
        }
      }
      ++ncomp;
    }
    const std::size_t ns = spheres_.size();
    std::vector<double> best_d(ns, std::numeric_limits<double>::infinity());
    std::vector<int> keep(ns, -1);
    for (int v = 0; v < nv; ++v) {
      const int l = label_[static_cast<std::size_t>(v)];
      if (l < 0) continue;
      const double d = (k_.mesh->vertices[static_cast<std::size_t>(v)] - spheres_[static_cast<std::size_t>(l)].centre).squaredNorm();
      if (d < best_d[static_cast<std::size_t>(l)]) {
        best_d[static_cast<std::size_t>(l)] = d;
        keep[static_cast<std::size_t>(l)] = comp[static_cast<std::size_t>(v)];
      }
    }
    for (int v = 0; v < nv; ++v) {
      const int l = label_[static_cast<std::size_t>(v)];
      if (l >= 0 && comp[static_cast<std::size_t>(v)] != keep[static_cast<std::size_t>(l)]) label_[static_cast<std::size_t>(v)] = -1;
    }
    // Majority fill in waves (decisions of one wave use the labels of the previous one).
    std::vector<int> frontier, next_label;
    for (int v = 0; v < nv; ++v)
      if (label_[static_cast<std::size_t>(v)] < 0) frontier.push_back(v);
    std::vector<std::pair<int, int>> counts;
    while (!frontier.empty()) {
      next_label.assign(frontier.size(), -1);
      bool changed = false;
      for (std::size_t q = 0; q < frontier.size(); ++q) {
        const int v = frontier[q];
        counts.clear();
        for (int e = k_.nb_start[static_cast<std::size_t>(v)]; e < k_.nb_start[static_cast<std::size_t>(v) + 1]; ++e) {
          const int l = label_[static_cast<std::size_t>(k_.nb[static_cast<std::size_t>(e)])];
          if (l < 0) continue;
          auto it = std::find_if(counts.begin(), counts.end(), [&](const auto& c) { return c.first == l; });
          if (it == counts.end()) counts.push_back({l, 1});
          else ++it->second;
        }
        if (counts.empty()) continue;
        const Eigen::Vector3d& x = k_.mesh->vertices[static_cast<std::size_t>(v)];
        int best = -1, best_n = 0;
        double best_d = 0;
        for (const auto& c : counts) {
          const double d = (x - spheres_[static_cast<std::size_t>(c.first)].centre).squaredNorm();
          if (c.second > best_n || (c.second == best_n && (d < best_d || (d == best_d && c.first < best)))) {
            best = c.first;
            best_n = c.second;
            best_d = d;
          }
        }
        next_label[q] = best;
        changed = true;
      }
      if (!changed) break;
      std::vector<int> rest;
      for (std::size_t q = 0; q < frontier.size(); ++q) {
        if (next_label[q] >= 0) label_[static_cast<std::size_t>(frontier[q])] = next_label[q];
        else rest.push_back(frontier[q]);
      }
      frontier.swap(rest);
    }
    // Spheres without a cluster are redundant.
    std::vector<char> has(ns, 0);
    for (int l : label_)
      if (l >= 0) has[static_cast<std::size_t>(l)] = 1;
    bool changed_alive = false;
    for (std::size_t s = 0; s < ns; ++s) {
      if (alive_[s] && !has[s]) {
        alive_[s] = 0;
        ++removed_;
        changed_alive = true;
      }
    }
    if (changed_alive) rebuild_centre_index();
    return frontier;
  }

  struct Violations {
    std::vector<int> labels;  ///< sorted, unique
    std::size_t b1 = 0, b2 = 0, b3 = 0;
    std::size_t total() const { return b1 + b2 + b3; }
  };

  Violations check() const {
    const std::size_t ns = spheres_.size();
    const auto& tri = k_.mesh->triangles;
    std::vector<int> vcount(ns, 0), ecount(ns, 0), fcount(ns, 0);
    for (int l : label_)
      if (l >= 0) ++vcount[static_cast<std::size_t>(l)];
    const std::size_t ne = k_.edges.size();
    std::vector<int> parent(ne);
    std::iota(parent.begin(), parent.end(), 0);
    for (const auto& e : k_.edges) {
      const int a = label_[static_cast<std::size_t>(e[0])], b = label_[static_cast<std::size_t>(e[1])];
      if (a == b && a >= 0) ++ecount[static_cast<std::size_t>(a)];
    }
    struct PairInfo {
      int root = -1;
      bool multi = false;
      int triples = 0;
    };
    std::unordered_map<std::uint64_t, PairInfo> pairs;
    std::unordered_map<std::array<int, 3>, int, TripleHash> triples;
    for (std::size_t f = 0; f < tri.size(); ++f) {
      const int la = label_[static_cast<std::size_t>(tri[f][0])], lb = label_[static_cast<std::size_t>(tri[f][1])],
                lc = label_[static_cast<std::size_t>(tri[f][2])];
      if (la == lb && lb == lc) {
        ++fcount[static_cast<std::size_t>(la)];
      } else if (la != lb && lb != lc && la != lc) {
        std::array<int, 3> t{la, lb, lc};
        std::sort(t.begin(), t.end());
        ++triples[t];
        ++pairs[pair_key(la, lb)].triples;
        ++pairs[pair_key(lb, lc)].triples;
        ++pairs[pair_key(la, lc)].triples;
      } else {
        // Two labels: the two mixed edges of this face are consecutive links of one chain.
        int mixed[2], m = 0;
        for (int k = 0; k < 3; ++k) {
          const int a = label_[static_cast<std::size_t>(tri[f][static_cast<std::size_t>(k)])];
          const int b = label_[static_cast<std::size_t>(tri[f][static_cast<std::size_t>((k + 1) % 3)])];
          if (a != b) mixed[m++] = k_.face_edges[f][static_cast<std::size_t>(k)];
        }
        if (m == 2) {
          const int ra = find_root(parent, mixed[0]), rb = find_root(parent, mixed[1]);
          if (ra != rb) parent[static_cast<std::size_t>(ra)] = rb;
        }
      }
    }
    for (std::size_t e = 0; e < ne; ++e) {
      const int a = label_[static_cast<std::size_t>(k_.edges[e][0])], b = label_[static_cast<std::size_t>(k_.edges[e][1])];
      if (a == b) continue;
      PairInfo& p = pairs[pair_key(a, b)];
      const int r = find_root(parent, static_cast<int>(e));
      if (p.root < 0) p.root = r;
      else if (p.root != r) p.multi = true;
    }
    Violations out;
    std::vector<char> bad(ns, 0);
    for (std::size_t s = 0; s < ns; ++s) {
      if (vcount[s] == 0) continue;
      if (vcount[s] - ecount[s] + fcount[s] != 1) {
        bad[s] = 1;
        ++out.b1;
      }
    }
    for (const auto& kv : pairs) {
      if (kv.second.multi || kv.second.triples != 2) {
        ++out.b2;
        bad[static_cast<std::size_t>(kv.first >> 32)] = 1;
        bad[static_cast<std::size_t>(kv.first & 0xffffffffu)] = 1;
      }
    }
    for (const auto& kv : triples) {
      if (kv.second != 1) {
        ++out.b3;
        for (int l : kv.first) bad[static_cast<std::size_t>(l)] = 1;
      }
    }
    for (std::size_t s = 0; s < ns; ++s)
      if (bad[s]) out.labels.push_back(static_cast<int>(s));
    return out;
  }

  /// Adds a sphere at carrier vertex v, placed on the local fit of the cloud (§9.3 fallback).
  void add_vertex_seed(int v) {
    const Eigen::Vector3d& x = k_.mesh->vertices[static_cast<std::size_t>(v)];
    const Eigen::Vector3d& n = k_.normal[static_cast<std::size_t>(v)];
    Sphere s;
    s.centre = x;
    s.centre_index = -1;
    s.radius_mm = std::max(0.5 * k_.mean_edge[static_cast<std::size_t>(v)], 1e-6);
    // The carrier vertex lies within about a voxel of the data: a fit that would move it
    // farther than two of its edges comes from a bad support, not from the surface. *Measured*
    // on LIDC2 with the old bound of 4 r_max (100 mm there): a seed 6 mm from every cloud
    // point, a spike that the optimisation left where it was.
    const double limit = 2.0 * k_.mean_edge[static_cast<std::size_t>(v)];
    const detail::LocalFit f = solver_.fit_near(x, n, 40);
    if (f.valid && (f.project(x) - x).norm() <= limit) {
      s.aux_point = f.project(x);
      s.normal = f.normal_at(x);
    } else {
      s.aux_point = x;
      s.normal = n;
      s.fallback = true;
    }
    push(s);
    ++vertex_seeds_;
  }

  /// Adds a sphere at the cloud point nearest the vertex of cluster j farthest from c_j.
  void add_repair_sphere(int j, const std::vector<int>& cluster) {
    const Sphere& sj = spheres_[static_cast<std::size_t>(j)];
    int far = cluster.front();
    double fd = -1;
    for (int v : cluster) {
      const double d = (k_.mesh->vertices[static_cast<std::size_t>(v)] - sj.centre).squaredNorm();
      if (d > fd) {
        fd = d;
        far = v;
      }
    }
    std::vector<std::size_t> idx;
    std::vector<double> d2;
    solver_.index().knn(k_.mesh->vertices[static_cast<std::size_t>(far)], 1, idx, d2);
    if (idx.empty() || used_centres_.count(static_cast<std::int64_t>(idx[0]))) {
      add_vertex_seed(far);
      return;
    }
    Sphere s = solver_.solve(idx[0], 0.5 * sj.radius_mm);
    push(s);
    ++inserted_;
  }

  /// One repair round over the violating labels; returns the number of spheres added.
  std::size_t repair(const std::vector<int>& bad, bool vertex_seeds_only) {
    std::vector<std::vector<int>> cluster(spheres_.size());
    std::vector<char> is_bad(spheres_.size(), 0);
    for (int j : bad) is_bad[static_cast<std::size_t>(j)] = 1;
    for (std::size_t v = 0; v < label_.size(); ++v)
      if (label_[v] >= 0 && is_bad[static_cast<std::size_t>(label_[v])]) cluster[static_cast<std::size_t>(label_[v])].push_back(static_cast<int>(v));
    const std::size_t before = spheres_.size();
    std::vector<std::pair<Eigen::Vector3d, double>> regions;
    for (int j : bad) {
      const auto& cl = cluster[static_cast<std::size_t>(j)];
      if (cl.empty()) continue;
      const double rj = spheres_[static_cast<std::size_t>(j)].radius_mm;
      if (vertex_seeds_only || static_cast<int>(cl.size()) < p_.small_cluster_vertices) {
        if (cl.size() == 1) continue;  // a single-vertex cell is already the finest possible
        for (int v : cl) add_vertex_seed(v);
      } else {
        add_repair_sphere(j, cl);
      }
      regions.push_back({spheres_[static_cast<std::size_t>(j)].centre, 2 * rj});
    }
    const std::size_t added = spheres_.size() - before;
    if (added == 0) return 0;
    rebuild_centre_index();
    for (std::size_t s = before; s < spheres_.size(); ++s)
      relabel_near(spheres_[s].centre, 2 * std::max(spheres_[s].radius_mm, 1e-6) + 1e-9);
    for (const auto& r : regions) relabel_near(r.first, r.second);
    // Vertex seeds must own their vertex even where a cloud centre coincides.
    for (std::size_t s = before; s < spheres_.size(); ++s)
      if (spheres_[s].centre_index < 0) {
        std::vector<std::size_t> idx;
        std::vector<double> d2;
        vertex_index_.knn(spheres_[s].centre, 1, idx, d2);
        if (!idx.empty() && d2[0] == 0.0) label_[idx[0]] = static_cast<int>(s);
      }
    return added;
  }

  /// Seeds a carrier vertex that no kept cluster reaches; it owns itself until the next cleanup.
  void seed_unreached(int v) {
    add_vertex_seed(v);
    rebuild_centre_index();
    label_[static_cast<std::size_t>(v)] = static_cast<int>(spheres_.size()) - 1;
  }

  std::size_t inserted() const { return inserted_; }
  std::size_t vertex_seeds() const { return vertex_seeds_; }
  bool alive(std::size_t s) const { return alive_[s] != 0; }

 private:
  void push(const Sphere& s) {
    spheres_.push_back(s);
    alive_.push_back(1);
    if (s.centre_index >= 0) used_centres_.insert(s.centre_index);
  }

  void rebuild_centre_index() {
    std::vector<Eigen::Vector3d> pts;
    centre_ids_.clear();
    for (std::size_t s = 0; s < spheres_.size(); ++s)
      if (alive_[s]) {
        pts.push_back(spheres_[s].centre);
        centre_ids_.push_back(static_cast<int>(s));
      }
    centre_index_ = std::make_unique<detail::PointIndex>(std::move(pts));
  }

  const detail::CoverSolver& solver_;
  const Carrier& k_;
  const ConnectivityParams& p_;
  std::vector<Sphere> spheres_;
  std::vector<char> alive_;
  std::unordered_set<std::int64_t> used_centres_;
  std::unique_ptr<detail::PointIndex> centre_index_;
  std::vector<int> centre_ids_;
  detail::PointIndex vertex_index_;
  std::vector<int> label_;
  std::size_t removed_ = 0, inserted_ = 0, vertex_seeds_ = 0;
};

bool directed_edges_ok(const TriangleMesh& m) {
  std::unordered_map<std::uint64_t, int> count;
  count.reserve(3 * m.triangles.size());
  auto key = [](int a, int b) {
    return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) | static_cast<std::uint32_t>(b);
  };
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) ++count[key(t[static_cast<std::size_t>(k)], t[static_cast<std::size_t>((k + 1) % 3)])];
  for (const auto& kv : count) {
    if (kv.second != 1) return false;
    const int a = static_cast<int>(kv.first >> 32), b = static_cast<int>(kv.first & 0xffffffffu);
    auto it = count.find(key(b, a));
    if (it == count.end() || it->second != 1) return false;
  }
  return !m.triangles.empty();
}

}  // namespace

DualResult detail::run_dual(const detail::CoverSolver& solver, const std::vector<Sphere>& spheres_in,
                            const TriangleMesh& carrier, const ConnectivityParams& params) {
  params.validate();
  Stopwatch sw;
  if (spheres_in.empty()) throw InvalidInput("dual_mesh: no spheres");
  const Carrier k = build_carrier(carrier);
  Partition part(solver, k, params, spheres_in);
  DualResult res;
  ConnectivityReport& rep = res.report;
  rep.carrier_vertices = carrier.vertices.size();
  rep.carrier_triangles = carrier.triangles.size();
  rep.spheres_in = spheres_in.size();

  // Hard cap on rounds: every round adds spheres, and in the limit each carrier vertex is a cell.
  const int hard_cap = params.max_repair_rounds + 200;
  Partition::Violations viol;
  for (int round = 0;; ++round) {
    const std::vector<int> unreached = part.cleanup();
    if (!unreached.empty()) {
      // A carrier component that no kept cluster reaches: seed it at one vertex per wave.
      part.seed_unreached(unreached.front());
      continue;
    }
    viol = part.check();
    if (round == 0) {
      rep.first_b1 = viol.b1;
      rep.first_b2 = viol.b2;
      rep.first_b3 = viol.b3;
    }
    if (viol.total() == 0 || round >= hard_cap) break;
    ++rep.repair_rounds;
    if (part.repair(viol.labels, round >= params.max_repair_rounds) == 0) break;
  }
  rep.final_violations = viol.total();
  rep.valid = viol.total() == 0;
  rep.spheres_inserted = part.inserted();
  rep.vertex_seeds = part.vertex_seeds();
  rep.spheres_removed = part.removed();

  // Dual extraction with the carrier's winding (§9.2).
  const auto& label = part.labels();
  auto& spheres = part.spheres();
  std::vector<int> vid(spheres.size(), -1);
  for (const auto& t : carrier.triangles) {
    const int a = label[static_cast<std::size_t>(t[0])], b = label[static_cast<std::size_t>(t[1])],
              c = label[static_cast<std::size_t>(t[2])];
    if (a == b || b == c || a == c) continue;
    std::array<int, 3> f{};
    const int ls[3] = {a, b, c};
    for (int q = 0; q < 3; ++q) {
      int& id = vid[static_cast<std::size_t>(ls[q])];
      if (id < 0) {
        id = static_cast<int>(res.spheres.size());
        res.spheres.push_back(spheres[static_cast<std::size_t>(ls[q])]);
      }
      f[static_cast<std::size_t>(q)] = id;
    }
    res.mesh.triangles.push_back(f);
  }
  for (const auto& s : res.spheres) res.mesh.vertices.push_back(s.aux_point);

  // Geometric embedding (§9.4): folded triangles move their farthest-displaced vertex to c_j.
  auto folded = [&](const std::array<int, 3>& t) {
    const Eigen::Vector3d& p0 = res.mesh.vertices[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d nt = (res.mesh.vertices[static_cast<std::size_t>(t[1])] - p0)
                                   .cross(res.mesh.vertices[static_cast<std::size_t>(t[2])] - p0);
    const Eigen::Vector3d nr = res.spheres[static_cast<std::size_t>(t[0])].normal +
                               res.spheres[static_cast<std::size_t>(t[1])].normal +
                               res.spheres[static_cast<std::size_t>(t[2])].normal;
    const double ln = nt.norm() * nr.norm();
    return !(ln > 0) || nt.dot(nr) < params.fold_cos * ln;
  };
  std::vector<char> moved(res.spheres.size(), 0);
  for (const auto& t : res.mesh.triangles) {
    if (!folded(t)) continue;
    ++rep.folds_found;
    int worst = -1;
    double wd = -1;
    for (int v : t) {
      const Sphere& s = res.spheres[static_cast<std::size_t>(v)];
      const double d = (s.aux_point - s.centre).norm();
      if (s.centre_index >= 0 && !moved[static_cast<std::size_t>(v)] && d > wd) {
        wd = d;
        worst = v;
      }
    }
    if (worst >= 0) {
      moved[static_cast<std::size_t>(worst)] = 1;
      res.mesh.vertices[static_cast<std::size_t>(worst)] = res.spheres[static_cast<std::size_t>(worst)].centre;
    }
  }
  for (const auto& t : res.mesh.triangles) rep.folds_left += folded(t) ? 1 : 0;

  rep.vertices = res.mesh.vertices.size();
  rep.triangles = res.mesh.triangles.size();
  rep.closed_oriented_manifold = directed_edges_ok(res.mesh);
  rep.seconds = sw.seconds();
  return res;
}

DualResult dual_mesh(const std::vector<Sphere>& spheres, const TriangleMesh& carrier, const PointCloud& cloud,
                     const CoverParams& cover, const ConnectivityParams& params) {
  cover.validate();
  params.validate();
  if (cloud.size() == 0 || !cloud.has_normals()) throw InvalidInput("dual_mesh: the point cloud is empty or has no normals");
  const detail::CoverSolver solver(cloud, cover);
  return detail::run_dual(solver, spheres, carrier, params);
}

nlohmann::json to_json(const ConnectivityReport& r) {
  return nlohmann::json{{"carrier_vertices", r.carrier_vertices},
                        {"carrier_triangles", r.carrier_triangles},
                        {"spheres_in", r.spheres_in},
                        {"spheres_inserted", r.spheres_inserted},
                        {"vertex_seeds", r.vertex_seeds},
                        {"spheres_removed", r.spheres_removed},
                        {"repair_rounds", r.repair_rounds},
                        {"first_violations", {{"b1", r.first_b1}, {"b2", r.first_b2}, {"b3", r.first_b3}}},
                        {"final_violations", r.final_violations},
                        {"valid", r.valid},
                        {"closed_oriented_manifold", r.closed_oriented_manifold},
                        {"vertices", r.vertices},
                        {"triangles", r.triangles},
                        {"folds_found", r.folds_found},
                        {"folds_left", r.folds_left},
                        {"seconds", r.seconds}};
}

}  // namespace ctmesh::surface
