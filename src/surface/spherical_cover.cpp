#include "surface/spherical_cover.h"

#include "core/errors.h"
#include "core/timer.h"
#include "surface/internal.h"

#include <Eigen/Dense>
#include <nlohmann/json.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>

namespace ctmesh::surface {

namespace {
template <class T>
void require(bool ok, const char* field, T value, const char* range) {
  if (!ok) {
    std::ostringstream s;
    s << "CoverParams." << field << " = " << value << " is outside " << range;
    throw InvalidParameter(s.str());
  }
}
}  // namespace

void CoverParams::validate() const {
  require(t_err > 0 && std::isfinite(t_err), "t_err", t_err, "(0, inf)");
  require(t_a >= 1 && std::isfinite(t_a), "t_a", t_a, "[1, inf)");
  require(r_min_mm > 0 && std::isfinite(r_min_mm), "r_min_mm", r_min_mm, "(0, inf)");
  require(r_max_rel > 0 && r_max_rel <= 1, "r_max_rel", r_max_rel, "(0, 1]");
  require(max_radius_thickness_rel >= 0 && std::isfinite(max_radius_thickness_rel), "max_radius_thickness_rel",
          max_radius_thickness_rel, "[0, inf)");
  require(thickness_neighbours >= 2, "thickness_neighbours", thickness_neighbours, "[2, inf)");
  require(max_radius_crease_rel >= 0 && std::isfinite(max_radius_crease_rel), "max_radius_crease_rel",
          max_radius_crease_rel, "[0, inf)");
  require(cover_factor > 0 && cover_factor <= 1, "cover_factor", cover_factor, "(0, 1]");
  require(normal_gate_cos >= -1 && normal_gate_cos < 1, "normal_gate_cos", normal_gate_cos, "[-1, 1)");
  require(projection_gate_cos >= -1 && projection_gate_cos < 1, "projection_gate_cos", projection_gate_cos, "[-1, 1)");
  require(weight_neighbours >= 1, "weight_neighbours", weight_neighbours, "[1, inf)");
  require(min_support >= 6, "min_support", min_support, "[6, inf)");
  require(eigen_cutoff_rel > 0 && eigen_cutoff_rel < 1, "eigen_cutoff_rel", eigen_cutoff_rel, "(0, 1)");
  require(max_bisection_steps >= 1, "max_bisection_steps", max_bisection_steps, "[1, inf)");
  require(bisection_tolerance_rel > 0, "bisection_tolerance_rel", bisection_tolerance_rel, "(0, inf)");
  require(static_cast<int>(normalisation) <= 2, "normalisation", static_cast<int>(normalisation), "{0, 1, 2}");
  require(static_cast<int>(aux_method) <= 1, "aux_method", static_cast<int>(aux_method), "{0, 1}");
}

namespace detail {

CoverSolver::CoverSolver(const PointCloud& cloud, const CoverParams& params)
    : cloud_(cloud), params_(params), index_(cloud.points) {
  const std::size_t n = cloud.size();
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const auto& p : cloud.points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  diag_ = std::max((hi - lo).norm(), 1e-9);
  weight_.assign(n, 0.0);
  std::vector<double> nn(n, 0.0);
  thickness_.assign(n, std::numeric_limits<double>::infinity());
  const std::size_t k = static_cast<std::size_t>(params.weight_neighbours) + 1;
  const bool thickness = params.max_radius_thickness_rel > 0 && cloud.has_normals();
  const std::size_t kt = static_cast<std::size_t>(params.thickness_neighbours);
  // One query per point for both: the k nearest are the first k of the kt nearest (the kd-tree
  // keeps them in order of distance and discovery, and its depth-first discovery order does not
  // depend on k), so the weights are those of a query of k alone.
  const std::size_t k_query = thickness ? std::max(k, kt) : k;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<std::size_t> idx;
    std::vector<double> d2;
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      index_.knn(cloud.points[i], k_query, idx, d2);
      const std::size_t kw = std::min(k, d2.size());
      double s = 0;
      for (std::size_t j = 1; j < kw; ++j) s += d2[j];
      weight_[i] = kw > 1 ? s / static_cast<double>(kw - 1) : 1.0;
      nn[i] = kw > 1 ? std::sqrt(d2[1]) : 0.0;
      if (!thickness) continue;
      for (std::size_t q = 1; q < std::min(kt, idx.size()); ++q)
        if (cloud.normals[idx[q]].dot(cloud.normals[i]) < -0.5) {
          thickness_[i] = std::sqrt(d2[q]);
          break;
        }
    }
  });
  double s = 0;
  for (double v : nn) s += v;  // sequential sum: deterministic
  spacing_ = n ? s / static_cast<double>(n) : 0.0;
  r_max_ = params.r_max_rel * diag_;
  r_min_ = std::min(params.r_min_mm, r_max_);
}

double CoverSolver::error_of(double q_min, double sum_w) const {
  switch (params_.normalisation) {
    case ErrorNormalisation::literal_mm: return std::sqrt(q_min) / diag_;
    case ErrorNormalisation::mean_normalised: return sum_w > 0 ? std::sqrt(q_min / sum_w) / diag_ : 0.0;
    case ErrorNormalisation::unit_diagonal:
    default: return std::sqrt(q_min) / (diag_ * diag_);
  }
}

namespace {
struct Quadric {
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  double e = 0, sum_w = 0;
  int count = 0;
};

/// Truncated pseudo-inverse minimiser y* (relative to the centre) and Q_min (§8.3).
void minimise(const Quadric& q, double cutoff, Eigen::Vector3d& y, double& q_min, Eigen::Vector3d* dominant) {
  y.setZero();
  q_min = q.e;
  if (q.count == 0) return;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(q.a);
  const Eigen::Vector3d lam = es.eigenvalues();  // ascending
  const double lmax = lam[2];
  if (!(lmax > 0)) return;
  for (int k = 0; k < 3; ++k) {
    if (lam[k] > cutoff * lmax) {
      const Eigen::Vector3d u = es.eigenvectors().col(k);
      y += (u.dot(q.b) / lam[k]) * u;
    }
  }
  q_min = std::max(0.0, q.e - q.b.dot(y));
  if (dominant) *dominant = es.eigenvectors().col(2);
}
}  // namespace

/// The crease limit's point: the third nearest that the normal gate refuses (CoverParams).
constexpr int kCreasePoints = 3;

Sphere CoverSolver::solve(std::size_t ci, double r_cap_mm, bool* mls_failed) const {
  const Eigen::Vector3d c = cloud_.points[ci];
  const Eigen::Vector3d nc = cloud_.normals[ci];
  const double t_a = params_.t_a;
  double rmax = std::min(r_max_, r_cap_mm);
  if (params_.max_radius_thickness_rel > 0 && std::isfinite(thickness_[ci]))
    rmax = std::min(rmax, std::max(params_.max_radius_thickness_rel * thickness_[ci], 0.5 * r_min_));

  std::vector<std::size_t> kidx;
  std::vector<double> kd2;
  index_.knn(c, static_cast<std::size_t>(params_.min_support), kidx, kd2);
  const double d_k = kd2.empty() ? 0.0 : std::sqrt(kd2.back());
  const double r_floor = std::min(std::max(r_min_, d_k / t_a), rmax);

  std::vector<std::pair<std::size_t, double>> raw;
  std::vector<std::pair<std::size_t, double>> gated;  // (index, d²), sorted by distance
  // Squared distance of the kCreasePoints-th nearest point whose normal the gate refuses: a
  // crease, or another sheet. A sphere that reaches it spans surfaces its quadric does not see.
  double out_d2 = std::numeric_limits<double>::infinity();
  auto query = [&](double big_r) {
    index_.radius(c, big_r, raw);  // sorted by distance
    gated.clear();
    int refused = 0;
    for (const auto& m : raw)
      if (cloud_.normals[m.first].dot(nc) > params_.normal_gate_cos) gated.push_back(m);
      else if (++refused == kCreasePoints) out_d2 = std::min(out_d2, m.second);
  };
  auto accumulate = [&](double r) {
    Quadric q;
    const double lim = (t_a * r) * (t_a * r), inv = 1.0 / (2 * r * r);
    for (const auto& m : gated) {
      if (m.second > lim) break;
      const double om = weight_[m.first] * std::exp(-m.second * inv);
      const Eigen::Vector3d& nj = cloud_.normals[m.first];
      const double s = nj.dot(cloud_.points[m.first] - c);
      q.a.noalias() += om * nj * nj.transpose();
      q.b += (om * s) * nj;
      q.e += om * s * s;
      q.sum_w += om;
      ++q.count;
    }
    return q;
  };
  auto error_at = [&](double r) {
    const double crease = params_.max_radius_crease_rel;
    if (crease > 0 && crease * r * crease * r > out_d2) return std::numeric_limits<double>::infinity();
    const Quadric q = accumulate(r);
    Eigen::Vector3d y;
    double qm;
    minimise(q, params_.eigen_cutoff_rel, y, qm, nullptr);
    return error_of(qm, q.sum_w);
  };

  const double t_err = params_.t_err;
  const double r0 = std::clamp(std::max(r_floor, 2 * spacing_), r_floor, rmax);
  query(t_a * r0);
  double good = -1, bad = -1;
  if (error_at(r0) <= t_err) {
    good = r0;
    double r = r0;
    while (r < rmax) {
      r = std::min(2 * r, rmax);
      query(t_a * r);
      if (error_at(r) <= t_err) {
        good = r;
      } else {
        bad = r;
        break;
      }
    }
  } else {
    bad = r0;
    if (r_floor < r0 && error_at(r_floor) <= t_err) good = r_floor;
  }
  Sphere s;
  s.centre = c;
  s.centre_index = static_cast<std::int64_t>(ci);
  if (good < 0) {
    good = r_floor;
    s.radius_at_floor = true;
  } else if (bad > 0) {
    for (int step = 0; step < params_.max_bisection_steps; ++step) {
      if ((bad - good) / good < params_.bisection_tolerance_rel) break;
      const double mid = std::sqrt(good * bad);
      if (error_at(mid) <= t_err) good = mid;
      else bad = mid;
    }
  }
  const double r = good;
  s.radius_mm = r;

  // Final quadric and auxiliary point (§8.3, §8.7).
  const Quadric q = accumulate(r);
  Eigen::Vector3d y, dom = nc;
  double qm;
  minimise(q, params_.eigen_cutoff_rel, y, qm, &dom);
  if (dom.dot(nc) < 0) dom = -dom;
  bool placed = false;
  bool failed = false;
  if (params_.aux_method == AuxPointMethod::mls_height_fit) {
    std::vector<std::size_t> idx;
    std::vector<double> w;
    Eigen::Vector3d nm = Eigen::Vector3d::Zero();
    const double lim = (t_a * r) * (t_a * r), inv = 1.0 / (2 * r * r);
    for (const auto& m : gated) {
      if (m.second > lim) break;
      const double om = std::exp(-m.second * inv);
      idx.push_back(m.first);
      w.push_back(om);
      nm += om * cloud_.normals[m.first];
    }
    nm = nm.norm() > 1e-12 ? nm.normalized() : nc;
    const LocalFit f = fit_height(cloud_, idx, w, c, nm, r);
    if (f.valid && idx.size() >= 6) {
      const Eigen::Vector3d x = f.project(c);
      if ((x - c).norm() <= r) {
        s.aux_point = x;
        s.normal = f.normal_at(c);
        placed = true;
      }
    }
    failed = !placed;
  }
  if (!placed) {
    const Eigen::Vector3d x = c + y;
    s.normal = dom;
    if (q.count > 0 && y.norm() <= r) {
      s.aux_point = x;
    } else {
      s.aux_point = c;
      s.fallback = true;
    }
  }
  if (mls_failed) *mls_failed = failed;
  return s;
}

LocalFit CoverSolver::fit_near(const Eigen::Vector3d& x, const Eigen::Vector3d& hint, int k,
                               AlgebraicSphere* sphere, Nearest* nearest) const {
  if (sphere) *sphere = AlgebraicSphere{};
  if (nearest) *nearest = Nearest{};
  // Per-thread buffers: the optimisation calls this millions of times (every vertex, every round).
  thread_local std::vector<std::size_t> idx, sel;
  thread_local std::vector<double> d2, w;
  sel.clear();
  w.clear();
  index_.knn(x, static_cast<std::size_t>(k), idx, d2);
  LocalFit bad;
  if (idx.empty()) return bad;
  const double h = std::max(std::sqrt(d2.back()), 1e-9);
  if (nearest) *nearest = Nearest{std::sqrt(d2.front()), idx.front()};
  const double inv = 1.0 / (2 * (0.5 * h) * (0.5 * h));
  Eigen::Vector3d nm = Eigen::Vector3d::Zero();
  for (std::size_t j = 0; j < idx.size(); ++j) {
    const Eigen::Vector3d& nj = cloud_.normals[idx[j]];
    if (nj.dot(hint) <= params_.projection_gate_cos) continue;
    const double om = std::exp(-d2[j] * inv);
    sel.push_back(idx[j]);
    w.push_back(om);
    nm += om * nj;
  }
  if (sel.size() < 6 || nm.norm() < 1e-12) return bad;
  LocalFit f = fit_height(cloud_, sel, w, x, nm.normalized(), h);
  if (sphere && f.valid) *sphere = pointcloud::fit_algebraic_sphere(cloud_, sel, w, x, h);
  return f;
}

}  // namespace detail

CoverReport summarise_cover(const std::vector<Sphere>& spheres) {
  CoverReport rep;
  rep.spheres = spheres.size();
  if (spheres.empty()) return rep;
  std::vector<double> r;
  r.reserve(spheres.size());
  double off = 0, sum = 0;
  for (const auto& s : spheres) {
    r.push_back(s.radius_mm);
    sum += s.radius_mm;
    off += (s.aux_point - s.centre).norm();
    rep.fallbacks += s.fallback ? 1 : 0;
    rep.floor_bound += s.radius_at_floor ? 1 : 0;
  }
  std::sort(r.begin(), r.end());
  auto pct = [&](double p) { return r[static_cast<std::size_t>(std::round(p * static_cast<double>(r.size() - 1)))]; };
  rep.radius_min_mm = r.front();
  rep.radius_p10_mm = pct(0.1);
  rep.radius_median_mm = pct(0.5);
  rep.radius_p90_mm = pct(0.9);
  rep.radius_max_mm = r.back();
  rep.radius_mean_mm = sum / static_cast<double>(r.size());
  rep.aux_offset_mean_mm = off / static_cast<double>(r.size());
  rep.fallback_rate = static_cast<double>(rep.fallbacks) / static_cast<double>(r.size());
  return rep;
}

CoverResult spherical_cover(const PointCloud& cloud, const CoverParams& params) {
  params.validate();
  if (cloud.size() == 0) throw InvalidInput("spherical_cover: the point cloud is empty");
  if (!cloud.has_normals()) throw InvalidInput("spherical_cover: the point cloud has no normals");
  Stopwatch sw;
  const detail::CoverSolver solver(cloud, params);
  CoverResult res = detail::run_cover(solver);
  res.report.seconds = sw.seconds();
  return res;
}

CoverResult detail::run_cover(const detail::CoverSolver& solver) {
  Stopwatch sw;
  const PointCloud& cloud = solver.cloud();
  const CoverParams& params = solver.params();
  const std::size_t n = cloud.size();

  // Seeded Fisher–Yates with mt19937 (its output sequence is fixed by the standard,
  // unlike std::shuffle / uniform_int_distribution, so every platform gets the same order).
  std::vector<std::size_t> perm(n);
  for (std::size_t i = 0; i < n; ++i) perm[i] = i;
  std::mt19937 rng(params.seed);
  for (std::size_t i = n - 1; i > 0; --i) std::swap(perm[i], perm[rng() % (i + 1)]);

  std::vector<char> covered(n, 0);
  CoverResult res;
  std::vector<std::pair<std::size_t, double>> hits;
  std::size_t pos = 0, solves = 0, mls_fail = 0, capped = 0;
  // Speculative batches: the next B uncovered points (in visiting order) are solved in
  // parallel, then accepted sequentially if still uncovered, which gives exactly the
  // sequential greedy result independent of the thread count.
  constexpr std::size_t kBatch = 64;
  std::vector<std::size_t> batch;
  std::vector<Sphere> solved;
  std::vector<char> failed;
  while (pos < n) {
    batch.clear();
    while (pos < n && batch.size() < kBatch) {
      if (!covered[perm[pos]]) batch.push_back(perm[pos]);
      ++pos;
    }
    if (batch.empty()) break;
    solved.assign(batch.size(), Sphere{});
    failed.assign(batch.size(), 0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, batch.size()), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t k = r.begin(); k != r.end(); ++k) {
        bool f = false;
        solved[k] = solver.solve(batch[k], std::numeric_limits<double>::infinity(), &f);
        failed[k] = f ? 1 : 0;
      }
    });
    solves += batch.size();
    for (std::size_t k = 0; k < batch.size(); ++k) {
      if (covered[batch[k]]) continue;
      const Sphere& s = solved[k];
      solver.index().radius(s.centre, params.cover_factor * s.radius_mm, hits);
      for (const auto& h : hits) covered[h.first] = 1;
      covered[batch[k]] = 1;
      mls_fail += failed[k] ? 1 : 0;
      if (s.radius_mm >= solver.r_max_mm() * (1 - 1e-12)) ++capped;
      res.spheres.push_back(s);
    }
  }
  res.report = summarise_cover(res.spheres);
  res.report.points = n;
  res.report.mls_failures = mls_fail;
  res.report.at_r_max = capped;
  res.report.bbox_diagonal_mm = solver.diagonal_mm();
  res.report.r_min_mm = solver.r_min_mm();
  res.report.r_max_mm = solver.r_max_mm();
  res.report.speculative_solves = solves;
  res.report.seconds = sw.seconds();
  return res;
}

nlohmann::json to_json(const CoverReport& r) {
  return nlohmann::json{{"points", r.points},
                        {"spheres", r.spheres},
                        {"fallbacks", r.fallbacks},
                        {"fallback_rate", r.fallback_rate},
                        {"mls_failures", r.mls_failures},
                        {"floor_bound", r.floor_bound},
                        {"at_r_max", r.at_r_max},
                        {"bbox_diagonal_mm", r.bbox_diagonal_mm},
                        {"r_min_mm", r.r_min_mm},
                        {"r_max_mm", r.r_max_mm},
                        {"radius_mm",
                         {{"min", r.radius_min_mm},
                          {"p10", r.radius_p10_mm},
                          {"median", r.radius_median_mm},
                          {"p90", r.radius_p90_mm},
                          {"max", r.radius_max_mm},
                          {"mean", r.radius_mean_mm}}},
                        {"aux_offset_mean_mm", r.aux_offset_mean_mm},
                        {"speculative_solves", r.speculative_solves},
                        {"seconds", r.seconds}};
}

}  // namespace ctmesh::surface
