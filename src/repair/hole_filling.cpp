// Liepa's hole filling on a plain TriangleMesh. The patch is small next to the mesh, so it
// keeps its own edge map (std::map) instead of a halfedge structure.
#include "repair/hole_filling.h"

#include "check/measures.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <utility>

namespace ctmesh::repair::detail {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Dihedral weight given to a triangle below the radius-ratio floor: worse than any real angle (≤ π).
constexpr double kBadTriangle = 4.0;

struct Weight {
  double angle = kInf;  // largest dihedral angle (rad) in the sub-triangulation
  double area = kInf;   // its area (mm²)
  bool operator<(const Weight& o) const {
    if (angle < o.angle - 1e-12) return true;
    if (angle > o.angle + 1e-12) return false;
    return area < o.area;
  }
};

double normal_angle(const Eigen::Vector3d& n1, const Eigen::Vector3d& n2) {
  const double l = n1.norm() * n2.norm();
  if (!(l > 0)) return M_PI;
  return std::acos(std::clamp(n1.dot(n2) / l, -1.0, 1.0));
}

Eigen::Vector3d normal(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  return (b - a).cross(c - a);
}

std::pair<int, int> key(int a, int b) { return a < b ? std::make_pair(a, b) : std::make_pair(b, a); }

// The growing patch: triangles (global vertex ids) and an undirected edge map over the live ones.
class Patch {
 public:
  Patch(const TriangleMesh& mesh, std::vector<Eigen::Vector3d>& added, const std::function<bool(int, int)>& has_edge)
      : mesh_(mesh), added_(added), has_edge_(has_edge) {}

  const Eigen::Vector3d& p(int v) const {
    const int nv = static_cast<int>(mesh_.vertices.size());
    return v < nv ? mesh_.vertices[v] : added_[v - nv];
  }
  int add(int a, int b, int c) {
    const int t = static_cast<int>(tris_.size());
    tris_.push_back({a, b, c});
    alive_.push_back(1);
    for (int k = 0; k < 3; ++k) edges_[key(tris_[t][k], tris_[t][(k + 1) % 3])].push_back(t);
    return t;
  }
  void kill(int t) {
    alive_[t] = 0;
    for (int k = 0; k < 3; ++k) {
      auto& v = edges_[key(tris_[t][k], tris_[t][(k + 1) % 3])];
      v.erase(std::remove(v.begin(), v.end(), t), v.end());
    }
  }
  bool edge_exists(int a, int b) const {
    auto it = edges_.find(key(a, b));
    if (it != edges_.end() && !it->second.empty()) return true;
    const int nv = static_cast<int>(mesh_.vertices.size());
    return a < nv && b < nv && has_edge_(a, b);
  }
  // Delaunay flip of edge {a, b} when both sides are patch triangles and the opposite angles
  // sum to more than π. Returns true when flipped.
  bool relax(int a, int b) {
    auto it = edges_.find(key(a, b));
    if (it == edges_.end() || it->second.size() != 2) return false;
    int t1 = it->second[0], t2 = it->second[1];
    // t1 holds a → b.
    auto has_dir = [&](int t, int x, int y) {
      for (int k = 0; k < 3; ++k)
        if (tris_[t][k] == x && tris_[t][(k + 1) % 3] == y) return true;
      return false;
    };
    if (!has_dir(t1, a, b)) std::swap(t1, t2);
    if (!has_dir(t1, a, b) || !has_dir(t2, b, a)) return false;
    auto third = [&](int t, int x, int y) {
      for (int v : tris_[t])
        if (v != x && v != y) return v;
      return -1;
    };
    const int c = third(t1, a, b), d = third(t2, a, b);
    if (c == d || edge_exists(c, d)) return false;
    auto angle_at = [&](int apex, int x, int y) {
      const Eigen::Vector3d u = p(x) - p(apex), w = p(y) - p(apex);
      return std::atan2(u.cross(w).norm(), u.dot(w));
    };
    if (angle_at(c, a, b) + angle_at(d, a, b) <= M_PI + 1e-12) return false;
    // The new pair must not fold over: both normals agree with the old ones.
    const Eigen::Vector3d n_old = normal(p(a), p(b), p(c)) + normal(p(b), p(a), p(d));
    if (normal(p(a), p(d), p(c)).dot(n_old) <= 0 || normal(p(d), p(b), p(c)).dot(n_old) <= 0) return false;
    kill(t1);
    kill(t2);
    add(a, d, c);
    add(d, b, c);
    return true;
  }
  void relax_all() {
    for (int pass = 0; pass < 100; ++pass) {
      bool any = false;
      std::vector<std::pair<int, int>> keys;
      for (const auto& [k, ts] : edges_)
        if (ts.size() == 2) keys.push_back(k);
      for (const auto& k : keys) any = relax(k.first, k.second) || any;
      if (!any) return;
    }
  }
  std::vector<std::array<int, 3>> live() const {
    std::vector<std::array<int, 3>> out;
    for (std::size_t t = 0; t < tris_.size(); ++t)
      if (alive_[t]) out.push_back(tris_[t]);
    return out;
  }
  const std::vector<std::array<int, 3>>& tris() const { return tris_; }
  bool alive(int t) const { return alive_[t]; }
  const std::map<std::pair<int, int>, std::vector<int>>& edges() const { return edges_; }

 private:
  const TriangleMesh& mesh_;
  std::vector<Eigen::Vector3d>& added_;
  const std::function<bool(int, int)>& has_edge_;
  std::vector<std::array<int, 3>> tris_;
  std::vector<std::uint8_t> alive_;
  std::map<std::pair<int, int>, std::vector<int>> edges_;
};

// Refinement (Liepa §3.2): split a triangle at its centroid when it is larger than the edge
// lengths around its corners (sigma, per vertex) suggest, then relax the edges it touched; then
// membrane fairing of the new vertices (`added`, numbered from nv), the loop fixed.
void refine_and_fair(Patch& patch, std::vector<Eigen::Vector3d>& added, std::map<int, double>& sigma, int nv,
                     const FillParams& params) {
  const double alpha = params.density_factor;
  for (int pass = 0; pass < 30; ++pass) {
    bool any = false;
    const int count = static_cast<int>(patch.tris().size());
    for (int t = 0; t < count; ++t) {
      if (!patch.alive(t)) continue;
      const auto tri = patch.tris()[t];
      const Eigen::Vector3d c = (patch.p(tri[0]) + patch.p(tri[1]) + patch.p(tri[2])) / 3.0;
      const double sc = (sigma[tri[0]] + sigma[tri[1]] + sigma[tri[2]]) / 3.0;
      bool split = true;
      for (int v : tri) {
        const double d = alpha * (c - patch.p(v)).norm();
        split = split && d > sc && d > sigma[v];
      }
      if (!split) continue;
      added.push_back(c);
      const int cv = nv + static_cast<int>(added.size()) - 1;
      sigma[cv] = sc;
      patch.kill(t);
      patch.add(tri[0], tri[1], cv);
      patch.add(tri[1], tri[2], cv);
      patch.add(tri[2], tri[0], cv);
      for (int k = 0; k < 3; ++k) patch.relax(tri[k], tri[(k + 1) % 3]);
      any = true;
    }
    if (!any) break;
    patch.relax_all();
  }

  if (!added.empty()) {
    std::vector<std::vector<int>> nbr(added.size());
    for (const auto& [k, ts] : patch.edges()) {
      if (ts.empty()) continue;
      if (k.first >= nv) nbr[k.first - nv].push_back(k.second);
      if (k.second >= nv) nbr[k.second - nv].push_back(k.first);
    }
    for (int it = 0; it < params.fairing_iterations; ++it)
      for (std::size_t i = 0; i < added.size(); ++i) {
        if (nbr[i].empty()) continue;
        Eigen::Vector3d s = Eigen::Vector3d::Zero();
        for (int v : nbr[i]) s += patch.p(v);
        added[i] = s / static_cast<double>(nbr[i].size());
      }
    patch.relax_all();
  }
}

}  // namespace

bool fill_hole(const TriangleMesh& mesh, const std::vector<int>& loop, const std::vector<int>& outer_apex,
               const std::vector<double>& edge_length_mm, const std::function<bool(int, int)>& has_edge,
               const FillParams& params, HolePatch& out) {
  out = HolePatch{};
  const int n = static_cast<int>(loop.size());
  if (n < 3) return false;
  const int nv = static_cast<int>(mesh.vertices.size());
  // The patch polygon runs against the loop: q[j] = loop[n − 1 − j]; its edge (q[j], q[j+1])
  // is the reverse of loop edge n − 2 − j, and its closing edge (q[n−1], q[0]) of loop edge n − 1.
  std::vector<int> q(n), apex(n), sigma_index(n);
  for (int j = 0; j < n; ++j) q[j] = loop[n - 1 - j];
  for (int j = 0; j + 1 < n; ++j) apex[j] = outer_apex[n - 2 - j];
  apex[n - 1] = outer_apex[n - 1];
  std::map<int, double> sigma;
  for (int i = 0; i < n; ++i) sigma[loop[i]] = edge_length_mm[i];
  auto P = [&](int v) -> const Eigen::Vector3d& { return mesh.vertices[v]; };
  auto outer_normal = [&](int j) {  // normal of the mesh face across patch edge j
    const int a = q[j], b = q[(j + 1) % n];
    return apex[j] < 0 ? Eigen::Vector3d(Eigen::Vector3d::Zero()) : normal(P(b), P(a), P(apex[j]));
  };

  std::vector<Eigen::Vector3d> added;
  Patch patch(mesh, added, has_edge);
  if (n <= params.max_dp_vertices) {
    std::vector<Weight> W(static_cast<std::size_t>(n) * n);
    std::vector<int> O(static_cast<std::size_t>(n) * n, -1);
    auto w = [&](int i, int k) -> Weight& { return W[static_cast<std::size_t>(i) * n + k]; };
    auto o = [&](int i, int k) -> int& { return O[static_cast<std::size_t>(i) * n + k]; };
    for (int i = 0; i + 1 < n; ++i) w(i, i + 1) = Weight{0.0, 0.0};
    auto chord_ok = [&](int i, int k) {
      if (k == i + 1 || (i == 0 && k == n - 1)) return true;
      return q[i] != q[k] && !has_edge(q[i], q[k]);
    };
    for (int len = 2; len < n; ++len)
      for (int i = 0; i + len < n; ++i) {
        const int k = i + len;
        if (!chord_ok(i, k)) continue;
        Weight best;
        int best_m = -1;
        for (int m = i + 1; m < k; ++m) {
          const Weight& wl = w(i, m);
          const Weight& wr = w(m, k);
          if (wl.angle == kInf || wr.angle == kInf) continue;
          const Eigen::Vector3d &a = P(q[i]), &b = P(q[m]), &c = P(q[k]);
          const Eigen::Vector3d nt = normal(a, b, c);
          double ang = std::max(wl.angle, wr.angle);
          ang = std::max(ang, m == i + 1 ? (apex[i] < 0 ? 0.0 : normal_angle(nt, outer_normal(i)))
                                         : normal_angle(nt, normal(a, P(q[o(i, m)]), b)));
          ang = std::max(ang, k == m + 1 ? (apex[m] < 0 ? 0.0 : normal_angle(nt, outer_normal(m)))
                                         : normal_angle(nt, normal(b, P(q[o(m, k)]), c)));
          if (i == 0 && k == n - 1 && apex[n - 1] >= 0) ang = std::max(ang, normal_angle(nt, outer_normal(n - 1)));
          if (check::radius_ratio(a, b, c) < params.min_radius_ratio ||
              (params.min_angle_deg > 0 && check::min_angle_deg(a, b, c) < params.min_angle_deg))
            ang = std::max(ang, kBadTriangle);
          const Weight cand{ang, wl.area + wr.area + 0.5 * nt.norm()};
          if (cand < best) {
            best = cand;
            best_m = m;
          }
        }
        w(i, k) = best;
        o(i, k) = best_m;
      }
    if (o(0, n - 1) < 0) return false;
    std::vector<std::pair<int, int>> stack{{0, n - 1}};
    while (!stack.empty()) {
      const auto [i, k] = stack.back();
      stack.pop_back();
      if (k - i < 2) continue;
      const int m = o(i, k);
      patch.add(q[i], q[m], q[k]);
      stack.push_back({i, m});
      stack.push_back({m, k});
    }
  } else {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    double s = 0;
    for (int v : q) {
      c += P(v);
      s += sigma[v];
    }
    added.push_back(c / n);
    const int cv = nv;
    sigma[cv] = s / n;
    for (int j = 0; j < n; ++j) patch.add(q[j], q[(j + 1) % n], cv);
  }
  patch.relax_all();

  refine_and_fair(patch, added, sigma, nv, params);
  out.faces = patch.live();
  out.new_vertices = std::move(added);
  return true;
}

bool fill_tube(const TriangleMesh& mesh, const std::vector<int>& loop_a, const std::vector<int>& loop_b,
               const std::vector<int>& outer_apex_a, const std::vector<int>& outer_apex_b,
               const std::vector<double>& edge_length_a_mm, const std::vector<double>& edge_length_b_mm,
               const std::function<bool(int, int)>& has_edge, const FillParams& params, HolePatch& out) {
  out = HolePatch{};
  const int n = static_cast<int>(loop_a.size()), m = static_cast<int>(loop_b.size());
  if (n < 3 || m < 3) return false;
  for (int a : loop_a)
    if (std::find(loop_b.begin(), loop_b.end(), a) != loop_b.end()) return false;
  const int nv = static_cast<int>(mesh.vertices.size());
  auto P = [&](int v) -> const Eigen::Vector3d& { return mesh.vertices[v]; };
  auto wrap = [](int i, int size) { return ((i % size) + size) % size; };
  auto A = [&](int i) { return loop_a[wrap(i, n)]; };
  auto B = [&](int j) { return loop_b[wrap(j, m)]; };
  // Normal of the mesh face on loop edge x → y with apex z (zero when there is none).
  auto outer_normal = [&](int x, int y, int z) {
    return z < 0 ? Eigen::Vector3d(Eigen::Vector3d::Zero()) : normal(P(x), P(y), P(z));
  };
  // Cost of a tube face: the angle to the mesh face it continues plus 1 − its radius ratio (and
  // a penalty below the floors).
  auto cost = [&](int x, int y, int z, const Eigen::Vector3d& no) {
    const Eigen::Vector3d &a = P(x), &b = P(y), &c = P(z);
    const double rho = check::radius_ratio(a, b, c);
    double w = (no.squaredNorm() > 0 ? normal_angle(normal(a, b, c), no) : 0.0) + (1.0 - rho);
    if (rho < params.min_radius_ratio || (params.min_angle_deg > 0 && check::min_angle_deg(a, b, c) < params.min_angle_deg))
      w += kBadTriangle;
    return w;
  };
  // The face of a step along A from rung (a_i, b_j), and of a step along B.
  auto cost_a = [&](int i, int j) {
    return cost(A(i + 1), A(i), B(j), outer_normal(A(i), A(i + 1), outer_apex_a[wrap(i, n)]));
  };
  auto cost_b = [&](int i, int j) {
    return cost(B(j), B(j - 1), A(i), outer_normal(B(j - 1), B(j), outer_apex_b[wrap(j - 1, m)]));
  };
  // A rung a_i – b_j is a new edge: it must not exist in the mesh already.
  auto rung_ok = [&](int i, int j) { return !has_edge(A(i), B(j)); };
  // Strip from the rung (a_0, b_s): a step along A adds (a_{i+1}, a_i, b_j), a step along B
  // (backwards, as its loop runs the other way round the tube) adds (b_j, b_{j−1}, a_i); n + m
  // faces back to the first rung. Dynamic programming over (i, steps along B), for every start s
  // (on long loops, the 8 vertices of B nearest to a_0).
  std::vector<int> starts(m);
  std::iota(starts.begin(), starts.end(), 0);
  if (static_cast<long>(n) * m * m > 4000000L) {
    std::sort(starts.begin(), starts.end(),
              [&](int x, int y) { return (P(B(x)) - P(A(0))).squaredNorm() < (P(B(y)) - P(A(0))).squaredNorm(); });
    starts.resize(std::min(m, 8));
  }
  double best_total = kInf;
  std::vector<std::array<int, 3>> best_faces;
  std::vector<double> C(static_cast<std::size_t>(n + 1) * (m + 1));
  std::vector<std::uint8_t> from(C.size());  // 0: a step along A, 1: along B
  auto at = [&](int i, int k) { return static_cast<std::size_t>(i) * (m + 1) + k; };
  for (int s : starts) {
    if (!rung_ok(0, s)) continue;
    std::fill(C.begin(), C.end(), kInf);
    C[at(0, 0)] = 0.0;
    // The rung reached at (i, k) is (a_i, b_{s−k}); the last one, (n, m), is the first again.
    auto reachable = [&](int i, int k) { return (i == n && k == m) || rung_ok(i, s - k); };
    for (int i = 0; i <= n; ++i)
      for (int k = 0; k <= m; ++k) {
        const double c0 = C[at(i, k)];
        if (c0 == kInf) continue;
        const int j = s - k;
        // Every rung once (the first is the last): the path leaves (0, 0) along A, never comes
        // to (n, 0) (the first rung again), and ends with a step along B.
        if (i < n && reachable(i + 1, k) && !(i + 1 == n && (k == 0 || k == m))) {
          const double c = c0 + cost_a(i, j);
          if (c < C[at(i + 1, k)]) {
            C[at(i + 1, k)] = c;
            from[at(i + 1, k)] = 0;
          }
        }
        if (k < m && i > 0 && reachable(i, k + 1)) {
          const double c = c0 + cost_b(i, j);
          if (c < C[at(i, k + 1)]) {
            C[at(i, k + 1)] = c;
            from[at(i, k + 1)] = 1;
          }
        }
      }
    if (!(C[at(n, m)] < best_total)) continue;
    best_total = C[at(n, m)];
    best_faces.clear();
    for (int i = n, k = m; i > 0 || k > 0;) {
      const int j = s - k;
      if (from[at(i, k)] == 0) {
        best_faces.push_back({A(i), A(i - 1), B(j)});
        --i;
      } else {
        best_faces.push_back({B(j + 1), B(j), A(i)});
        --k;
      }
    }
  }
  if (best_total == kInf) return false;
  std::vector<Eigen::Vector3d> added;
  Patch patch(mesh, added, has_edge);
  for (const auto& t : best_faces) patch.add(t[0], t[1], t[2]);
  patch.relax_all();
  std::map<int, double> sigma;
  for (int i = 0; i < n; ++i) sigma[loop_a[i]] = edge_length_a_mm[i];
  for (int j = 0; j < m; ++j) sigma[loop_b[j]] = edge_length_b_mm[j];
  refine_and_fair(patch, added, sigma, nv, params);
  out.faces = patch.live();
  out.new_vertices = std::move(added);
  return true;
}

}  // namespace ctmesh::repair::detail
