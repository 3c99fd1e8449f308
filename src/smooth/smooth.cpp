// The smoothers work on a compressed neighbour list (CSR) built from the triangle list rather
// than on the OpenMesh type: they need only vertex–vertex adjacency and the corners of each
// triangle, and a flat array is several times faster to sweep in parallel than halfedges.
#include "smooth/smooth.h"
#include "core/stats.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <utility>
#include <vector>

#include "check/measures.h"
#include "core/errors.h"

namespace ctmesh::smooth {

namespace {

using Vec = Eigen::Vector3d;
using Points = std::vector<Vec>;

// Vertex adjacency: neighbours of v are nbr[start[v] .. start[v+1]), sorted.
struct Adjacency {
  std::vector<int> start;
  std::vector<int> nbr;
  int degree(int v) const { return start[v + 1] - start[v]; }
  // Position of u in v's row (u must be a neighbour).
  int slot(int v, int u) const {
    const auto b = nbr.begin() + start[v], e = nbr.begin() + start[v + 1];
    return static_cast<int>(std::lower_bound(b, e, u) - nbr.begin());
  }
};

Adjacency build_adjacency(const TriangleMesh& m) {
  const int nv = static_cast<int>(m.vertices.size());
  std::vector<std::pair<int, int>> half;
  half.reserve(m.triangles.size() * 6);
  for (const auto& t : m.triangles)
    for (int c = 0; c < 3; ++c) {
      const int a = t[c], b = t[(c + 1) % 3];
      half.emplace_back(a, b);
      half.emplace_back(b, a);
    }
  std::sort(half.begin(), half.end());
  half.erase(std::unique(half.begin(), half.end()), half.end());
  Adjacency adj;
  adj.start.assign(nv + 1, 0);
  for (const auto& h : half) ++adj.start[h.first + 1];
  for (int v = 0; v < nv; ++v) adj.start[v + 1] += adj.start[v];
  adj.nbr.resize(half.size());
  for (std::size_t k = 0; k < half.size(); ++k) adj.nbr[k] = half[k].second;
  return adj;
}

template <class F>
void for_vertices(int n, const F& f) {
  tbb::parallel_for(tbb::blocked_range<int>(0, n, 2048), [&](const tbb::blocked_range<int>& r) {
    for (int v = r.begin(); v < r.end(); ++v) f(v);
  });
}

double cot(const Vec& apex, const Vec& b, const Vec& c) {
  const Vec u = b - apex, w = c - apex;
  const double s = u.cross(w).norm();
  if (!(s > 1e-300)) return 0.0;
  return u.dot(w) / s;
}

// Per-neighbour-slot weights of the umbrella operator for the current positions.
std::vector<double> umbrella_weights(const TriangleMesh& m, const Adjacency& adj, const Points& x, Weights weights) {
  std::vector<double> w(adj.nbr.size(), 1.0);
  if (weights == Weights::uniform) return w;
  std::fill(w.begin(), w.end(), 0.0);
  // Each corner's cotangent goes to the opposite edge, in both directions. Sequential: slots
  // are shared between triangles (it is a small part of one step).
  for (const auto& t : m.triangles)
    for (int c = 0; c < 3; ++c) {
      const int a = t[c], b = t[(c + 1) % 3], d = t[(c + 2) % 3];
      const double h = 0.5 * cot(x[a], x[b], x[d]);
      w[adj.slot(b, d)] += h;
      w[adj.slot(d, b)] += h;
    }
  for (auto& v : w) v = std::max(v, 0.0);
  return w;
}

// mean_w(N(v)) − x_v for every vertex (0 for isolated vertices).
void umbrella(const Adjacency& adj, const std::vector<double>& w, const Points& x, Points& out) {
  out.resize(x.size());
  for_vertices(static_cast<int>(x.size()), [&](int v) {
    Vec s = Vec::Zero();
    double ws = 0.0;
    for (int k = adj.start[v]; k < adj.start[v + 1]; ++k) {
      s += w[k] * x[adj.nbr[k]];
      ws += w[k];
    }
    if (!(ws > 0.0)) {  // all weights clamped: uniform fallback
      s.setZero();
      for (int k = adj.start[v]; k < adj.start[v + 1]; ++k) s += x[adj.nbr[k]];
      ws = adj.degree(v);
    }
    out[v] = ws > 0.0 ? Vec(s / ws - x[v]) : Vec::Zero();
  });
}

void laplacian_step(const TriangleMesh& m, const Adjacency& adj, Weights weights, double lambda, Points& x) {
  Points d;
  umbrella(adj, umbrella_weights(m, adj, x, weights), x, d);
  for_vertices(static_cast<int>(x.size()), [&](int v) { x[v] += lambda * d[v]; });
}

void hc_step(const TriangleMesh& m, const Adjacency& adj, Weights weights, double alpha, double beta, const Points& o,
             Points& x) {
  const std::vector<double> w = umbrella_weights(m, adj, x, weights);
  Points d;
  umbrella(adj, w, x, d);
  const int n = static_cast<int>(x.size());
  Points p(n), b(n);
  for_vertices(n, [&](int v) {
    p[v] = x[v] + d[v];  // λ = 1
    b[v] = p[v] - (alpha * o[v] + (1.0 - alpha) * x[v]);
  });
  // p_i ← p_i − (β b_i + (1 − β) mean_w(b_j)), the same weights as the umbrella step.
  Points mb;
  umbrella(adj, w, b, mb);  // mean_w(b) − b
  for_vertices(n, [&](int v) {
    const Vec mean_b = mb[v] + b[v];
    x[v] = p[v] - (beta * b[v] + (1.0 - beta) * (adj.degree(v) > 0 ? mean_b : b[v]));
  });
}

// Area-weighted vertex normals: Σ of the unnormalised face normals (twice the area × unit normal).
Points vertex_normals(const TriangleMesh& m, const Points& x) {
  Points n(x.size(), Vec::Zero());
  for (const auto& t : m.triangles) {
    const Vec fn = (x[t[1]] - x[t[0]]).cross(x[t[2]] - x[t[0]]);
    for (int c = 0; c < 3; ++c) n[t[c]] += fn;
  }
  for (auto& v : n) {
    const double l = v.norm();
    v = l > 0.0 ? Vec(v / l) : Vec::Zero();
  }
  return n;
}

// Vertices within `radius` of v reached by breadth-first search over edges through vertices
// that are themselves within the radius (v excluded). `mark`/`stamp` avoid clearing per call.
void gather(const Adjacency& adj, const Points& x, int v, double radius, std::vector<int>& mark, int stamp,
            std::vector<int>& out) {
  out.clear();
  const double r2 = radius * radius;
  std::size_t head = 0;
  std::vector<int>& queue = out;  // the visited list is the queue
  mark[v] = stamp;
  for (int k = adj.start[v]; k < adj.start[v + 1]; ++k) {
    const int u = adj.nbr[k];
    if (mark[u] == stamp) continue;
    mark[u] = stamp;
    if ((x[u] - x[v]).squaredNorm() <= r2) queue.push_back(u);
  }
  while (head < queue.size()) {
    const int q = queue[head++];
    for (int k = adj.start[q]; k < adj.start[q + 1]; ++k) {
      const int u = adj.nbr[k];
      if (mark[u] == stamp) continue;
      mark[u] = stamp;
      if ((x[u] - x[v]).squaredNorm() <= r2) queue.push_back(u);
    }
  }
}

// Per-thread scratch for gather().
struct Scratch {
  std::vector<int> mark;
  std::vector<int> list;
  int stamp = 0;
};

template <class F>
void for_vertices_scratch(int n, const F& f) {
  tbb::enumerable_thread_specific<Scratch> scratch;
  tbb::parallel_for(tbb::blocked_range<int>(0, n, 1024), [&](const tbb::blocked_range<int>& r) {
    Scratch& s = scratch.local();
    if (s.mark.empty()) s.mark.assign(n, -1);
    for (int v = r.begin(); v < r.end(); ++v) {
      ++s.stamp;
      f(v, s);
    }
  });
}

double mean_edge_length(const Adjacency& adj, const Points& x) {
  double s = 0.0;
  std::size_t n = 0;
  for (int v = 0; v + 1 < static_cast<int>(adj.start.size()); ++v)
    for (int k = adj.start[v]; k < adj.start[v + 1]; ++k)
      if (adj.nbr[k] > v) {
        s += (x[adj.nbr[k]] - x[v]).norm();
        ++n;
      }
  return n > 0 ? s / static_cast<double>(n) : 0.0;
}

// σ_s of §11.5: the median over vertices of the standard deviation of the offsets in each
// neighbourhood (vertices with fewer than two neighbours are skipped).
double derive_sigma_s(const TriangleMesh& m, const Adjacency& adj, const Points& x, double sigma_c) {
  const Points n = vertex_normals(m, x);
  const int nv = static_cast<int>(x.size());
  std::vector<double> sd(nv, -1.0);
  for_vertices_scratch(nv, [&](int v, Scratch& s) {
    gather(adj, x, v, 2.0 * sigma_c, s.mark, s.stamp, s.list);
    if (s.list.size() < 2) return;
    double sum = 0.0, sum2 = 0.0;
    for (int q : s.list) {
      const double h = n[v].dot(x[q] - x[v]);
      sum += h;
      sum2 += h * h;
    }
    const double k = static_cast<double>(s.list.size());
    const double mean = sum / k;
    sd[v] = std::sqrt(std::max(0.0, sum2 / k - mean * mean));
  });
  std::vector<double> vals;
  vals.reserve(nv);
  for (double d : sd)
    if (d >= 0.0) vals.push_back(d);
  return median(std::move(vals));
}

// One Fleishman iteration: v ← v + n · Σ w_c w_s h / Σ w_c w_s over the neighbourhood.
double bilateral_step(const TriangleMesh& m, const Adjacency& adj, double sigma_c, double sigma_s, Points& x) {
  const Points n = vertex_normals(m, x);
  const int nv = static_cast<int>(x.size());
  Points out(x);
  std::vector<std::size_t> count(nv, 0);
  const double ic = 1.0 / (2.0 * sigma_c * sigma_c);
  const double is = sigma_s > 0.0 ? 1.0 / (2.0 * sigma_s * sigma_s) : std::numeric_limits<double>::infinity();
  for_vertices_scratch(nv, [&](int v, Scratch& s) {
    if (n[v].squaredNorm() == 0.0) return;
    gather(adj, x, v, 2.0 * sigma_c, s.mark, s.stamp, s.list);
    count[v] = s.list.size();
    double sum = 0.0, norm = 0.0;
    for (int q : s.list) {
      const Vec d = x[q] - x[v];
      const double t2 = d.squaredNorm();
      const double h = n[v].dot(d);
      const double wc = std::exp(-t2 * ic);
      const double ws = std::isinf(is) ? (h == 0.0 ? 1.0 : 0.0) : std::exp(-h * h * is);
      sum += wc * ws * h;
      norm += wc * ws;
    }
    if (norm > 0.0) out[v] = x[v] + n[v] * (sum / norm);
  });
  x.swap(out);
  double total = 0.0;
  for (auto c : count) total += static_cast<double>(c);
  return nv > 0 ? total / nv : 0.0;
}

void check_input(const TriangleMesh& m) {
  const int nv = static_cast<int>(m.vertices.size());
  for (std::size_t v = 0; v < m.vertices.size(); ++v)
    if (!m.vertices[v].allFinite())
      throw InvalidInput("smooth_mesh: vertex " + std::to_string(v) + " has a non-finite coordinate");
  for (std::size_t f = 0; f < m.triangles.size(); ++f) {
    const auto& t = m.triangles[f];
    for (int c = 0; c < 3; ++c)
      if (t[c] < 0 || t[c] >= nv)
        throw InvalidInput("smooth_mesh: triangle " + std::to_string(f) + " has vertex index " + std::to_string(t[c]) +
                           " out of range");
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2])
      throw InvalidInput("smooth_mesh: triangle " + std::to_string(f) + " repeats a vertex index");
  }
}

}  // namespace

const char* to_string(Method method) {
  switch (method) {
    case Method::laplacian: return "laplacian";
    case Method::taubin: return "taubin";
    case Method::hc: return "hc";
    case Method::bilateral: return "bilateral";
  }
  return "?";
}

const char* to_string(Weights weights) { return weights == Weights::uniform ? "uniform" : "cotangent"; }

Method parse_method(const std::string& name) {
  for (Method m : {Method::laplacian, Method::taubin, Method::hc, Method::bilateral})
    if (name == to_string(m)) return m;
  throw InvalidParameter("smooth method '" + name + "': expected laplacian, taubin, hc or bilateral");
}

Weights parse_weights(const std::string& name) {
  if (name == "uniform") return Weights::uniform;
  if (name == "cotangent") return Weights::cotangent;
  throw InvalidParameter("smooth weights '" + name + "': expected uniform or cotangent");
}

void SmoothParams::validate() const {
  auto bad = [](const std::string& field, double v, const std::string& range) {
    throw InvalidParameter("SmoothParams::" + field + " = " + std::to_string(v) + ": must be " + range);
  };
  if (iterations < 0) bad("iterations", iterations, ">= 0");
  if (!(lambda > 0.0 && lambda <= 1.0)) bad("lambda", lambda, "in (0, 1]");
  if (!(taubin_lambda > 0.0 && std::isfinite(taubin_lambda))) bad("taubin_lambda", taubin_lambda, "> 0");
  if (!(taubin_mu < -taubin_lambda && std::isfinite(taubin_mu))) bad("taubin_mu", taubin_mu, "< -taubin_lambda");
  if (!(hc_alpha >= 0.0 && hc_alpha <= 1.0)) bad("hc_alpha", hc_alpha, "in [0, 1]");
  if (!(hc_beta >= 0.0 && hc_beta <= 1.0)) bad("hc_beta", hc_beta, "in [0, 1]");
  if (!(bilateral_sigma_c_mm >= 0.0 && std::isfinite(bilateral_sigma_c_mm)))
    bad("bilateral_sigma_c_mm", bilateral_sigma_c_mm, ">= 0 (0 = mean edge length)");
  if (!(bilateral_sigma_s_mm >= 0.0 && std::isfinite(bilateral_sigma_s_mm)))
    bad("bilateral_sigma_s_mm", bilateral_sigma_s_mm, ">= 0 (0 = median neighbourhood offset deviation)");
}

SmoothResult smooth_mesh(const TriangleMesh& mesh, const SmoothParams& params) {
  params.validate();
  check_input(mesh);
  const auto t0 = std::chrono::steady_clock::now();
  SmoothResult res;
  SmoothReport& rep = res.report;
  rep.method = params.method;
  rep.weights = params.weights;
  rep.iterations = params.iterations;
  rep.vertices = mesh.vertices.size();
  rep.triangles = mesh.triangles.size();
  rep.area_before_mm2 = check::surface_area_mm2(mesh);
  rep.volume_before_mm3 = check::signed_volume_mm3(mesh);

  const Adjacency adj = build_adjacency(mesh);
  Points x = mesh.vertices;
  const Points original = mesh.vertices;
  if (params.method == Method::bilateral) {
    rep.sigma_c_mm = params.bilateral_sigma_c_mm > 0.0 ? params.bilateral_sigma_c_mm : mean_edge_length(adj, x);
    rep.sigma_s_mm = params.bilateral_sigma_s_mm > 0.0 ? params.bilateral_sigma_s_mm
                                                        : (rep.sigma_c_mm > 0.0 ? derive_sigma_s(mesh, adj, x, rep.sigma_c_mm) : 0.0);
  }
  for (int it = 0; it < params.iterations; ++it) {
    switch (params.method) {
      case Method::laplacian: laplacian_step(mesh, adj, params.weights, params.lambda, x); break;
      case Method::taubin:
        laplacian_step(mesh, adj, params.weights, params.taubin_lambda, x);
        laplacian_step(mesh, adj, params.weights, params.taubin_mu, x);
        break;
      case Method::hc: hc_step(mesh, adj, params.weights, params.hc_alpha, params.hc_beta, original, x); break;
      case Method::bilateral: {
        if (!(rep.sigma_c_mm > 0.0)) break;  // no edges: nothing to do
        const double nb = bilateral_step(mesh, adj, rep.sigma_c_mm, rep.sigma_s_mm, x);
        if (it == 0) rep.mean_neighbourhood = nb;
        break;
      }
    }
  }
  res.mesh.triangles = mesh.triangles;
  res.mesh.vertices = std::move(x);
  double sum = 0.0;
  for (std::size_t v = 0; v < original.size(); ++v) {
    const double d = (res.mesh.vertices[v] - original[v]).norm();
    rep.max_displacement_mm = std::max(rep.max_displacement_mm, d);
    sum += d;
  }
  rep.mean_displacement_mm = original.empty() ? 0.0 : sum / static_cast<double>(original.size());
  rep.area_after_mm2 = check::surface_area_mm2(res.mesh);
  rep.volume_after_mm3 = check::signed_volume_mm3(res.mesh);
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

nlohmann::json to_json(const SmoothParams& p) {
  nlohmann::json j = {{"method", to_string(p.method)}, {"iterations", p.iterations}};
  switch (p.method) {
    case Method::laplacian: j["weights"] = to_string(p.weights); j["lambda"] = p.lambda; break;
    case Method::taubin:
      j["weights"] = to_string(p.weights);
      j["lambda"] = p.taubin_lambda;
      j["mu"] = p.taubin_mu;
      j["iteration_convention"] = "one iteration = lambda step + mu step";
      break;
    case Method::hc: j["weights"] = to_string(p.weights); j["alpha"] = p.hc_alpha; j["beta"] = p.hc_beta; break;
    case Method::bilateral:
      j["sigma_c_mm"] = p.bilateral_sigma_c_mm;
      j["sigma_s_mm"] = p.bilateral_sigma_s_mm;
      break;
  }
  return j;
}

nlohmann::json to_json(const SmoothReport& r) {
  nlohmann::json j = {{"method", to_string(r.method)},
                      {"iterations", r.iterations},
                      {"vertices", r.vertices},
                      {"triangles", r.triangles},
                      {"area_before_mm2", r.area_before_mm2},
                      {"area_after_mm2", r.area_after_mm2},
                      {"area_change", r.area_change()},
                      {"volume_before_mm3", r.volume_before_mm3},
                      {"volume_after_mm3", r.volume_after_mm3},
                      {"volume_change", r.volume_change()},
                      {"max_displacement_mm", r.max_displacement_mm},
                      {"mean_displacement_mm", r.mean_displacement_mm},
                      {"seconds", r.seconds}};
  if (r.method == Method::bilateral) {
    j["sigma_c_mm"] = r.sigma_c_mm;
    j["sigma_s_mm"] = r.sigma_s_mm;
    j["mean_neighbourhood"] = r.mean_neighbourhood;
  } else {
    j["weights"] = to_string(r.weights);
  }
  return j;
}

}  // namespace ctmesh::smooth
