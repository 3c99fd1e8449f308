#include "pointcloud/normals.h"

#include "core/errors.h"
#include "core/stats.h"
#include "core/timer.h"

#include <Eigen/Eigenvalues>
#include <nlohmann/json.hpp>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <limits>
#include <cmath>
#include <queue>
#include <string>

namespace ctmesh::pointcloud {

namespace {

struct Local {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double lambda[3] = {0, 0, 0};
  double mean_distance_mm = 0;       // over the (balanced) neighbourhood: the weight scale μ
  double mean_knn_distance_mm = 0;   // over the plain k nearest: outlier test (a)
  std::vector<int> knn;              // the plain k nearest
  std::vector<int> neighbours;
};

}  // namespace

double OrientationField::sample(const Eigen::Vector3d& p) const {
  const Grid& g = *grid;
  const double fi = std::clamp(p.x() / g.spacing_x_mm, 0.0, g.nx - 1.0);
  const double fj = std::clamp(p.y() / g.spacing_y_mm, 0.0, g.ny - 1.0);
  const double fk = std::clamp(g.fractional_slice(p.z()), 0.0, g.nz - 1.0);
  const int i0 = std::min(static_cast<int>(fi), std::max(g.nx - 2, 0)), j0 = std::min(static_cast<int>(fj), std::max(g.ny - 2, 0)),
            k0 = std::min(static_cast<int>(fk), std::max(g.nz - 2, 0));
  const int i1 = std::min(i0 + 1, g.nx - 1), j1 = std::min(j0 + 1, g.ny - 1), k1 = std::min(k0 + 1, g.nz - 1);
  const double tx = fi - i0, ty = fj - j0, tz = fk - k0;
  auto v = [&](int i, int j, int k) {
    if (box == nullptr) return static_cast<double>((*values)[g.index(i, j, k)]);
    return box->contains(i, j, k) ? static_cast<double>((*values)[box->index(i, j, k)])
                                  : std::numeric_limits<double>::infinity();
  };
  const double c00 = v(i0, j0, k0) * (1 - tx) + v(i1, j0, k0) * tx, c10 = v(i0, j1, k0) * (1 - tx) + v(i1, j1, k0) * tx;
  const double c01 = v(i0, j0, k1) * (1 - tx) + v(i1, j0, k1) * tx, c11 = v(i0, j1, k1) * (1 - tx) + v(i1, j1, k1) * tx;
  return ((c00 * (1 - ty) + c10 * ty) * (1 - tz)) + ((c01 * (1 - ty) + c11 * ty) * tz);
}

Eigen::Vector3d OrientationField::outward(const Eigen::Vector3d& p) const {
  if (grid == nullptr || values == nullptr) return Eigen::Vector3d::Zero();
  const Grid& g = *grid;
  const double hx = 0.5 * g.spacing_x_mm, hy = 0.5 * g.spacing_y_mm;
  const double hz = 0.5 * std::max(g.mean_slice_step_mm(), g.spacing_x_mm);
  Eigen::Vector3d grad((sample(p + Eigen::Vector3d(hx, 0, 0)) - sample(p - Eigen::Vector3d(hx, 0, 0))) / (2 * hx),
                       (sample(p + Eigen::Vector3d(0, hy, 0)) - sample(p - Eigen::Vector3d(0, hy, 0))) / (2 * hy),
                       (sample(p + Eigen::Vector3d(0, 0, hz)) - sample(p - Eigen::Vector3d(0, 0, hz))) / (2 * hz));
  if (!increases_outward) grad = -grad;
  const double len = grad.norm();
  return len > 0 && std::isfinite(len) ? Eigen::Vector3d(grad / len) : Eigen::Vector3d::Zero();
}

void NormalParams::validate() const {
  neighbourhood.validate();
  auto bad = [](const std::string& f, double v) {
    throw InvalidParameter("NormalParams." + f + " out of range, got " + std::to_string(v));
  };
  if (!(unreliable_ratio > 0 && unreliable_ratio < 1)) bad("unreliable_ratio (must be in (0, 1))", unreliable_ratio);
  if (!(outlier_mad_factor > 0)) bad("outlier_mad_factor (must be > 0)", outlier_mad_factor);
  if (!(max_surface_variation > 0 && max_surface_variation <= 1.0 / 3.0))
    bad("max_surface_variation (must be in (0, 1/3])", max_surface_variation);
  if (!(ambiguous_cos >= 0 && ambiguous_cos < 1)) bad("ambiguous_cos (must be in [0, 1))", ambiguous_cos);
  if (!(compatibility_gate_cos >= -1 && compatibility_gate_cos <= 1))
    bad("compatibility_gate_cos (must be in [-1, 1])", compatibility_gate_cos);
}

nlohmann::json to_json(const NormalReport& r) {
  return {{"points_in", r.points_in}, {"points_out", r.points_out}, {"outliers_distance", r.outliers_distance},
          {"outliers_variation", r.outliers_variation}, {"unreliable", r.unreliable},
          {"oriented_by_field", r.oriented_by_field}, {"oriented_by_previous", r.oriented_by_previous},
          {"oriented_by_propagation", r.oriented_by_propagation}, {"unoriented", r.unoriented},
          {"seconds", r.seconds}};
}

NormalResult estimate_normals(const PointCloud& input, const OrientationField* field, const NormalParams& params) {
  params.validate();
  Stopwatch clock;
  if (field != nullptr && (field->grid == nullptr || field->values == nullptr ||
                           field->values->size() != (field->box ? field->box->voxel_count() : field->grid->voxel_count())))
    throw InvalidInput("estimate_normals: orientation field size does not match its grid");
  const bool has_prev = input.has_normals();
  const bool gate = has_prev && params.compatibility_gate_cos > -1.0;
  NormalResult result;
  result.report.points_in = input.size();
  const std::size_t n = input.size();

  // Make sure the neighbourhood code sees a slice array.
  PointCloud work = input;
  if (work.slice.size() != n) work.slice.assign(n, -1);
  if (work.source.size() != n) work.source.assign(n, PointSource::contour);

  std::vector<Local> local(n);
  {
    const KdTree tree(work.points);
    tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
      std::vector<Neighbour> plain;
      std::vector<Neighbour> nb =
          neighbourhood(work, tree, static_cast<int>(i), params.neighbourhood, params.remove_outliers ? &plain : nullptr);
      if (gate) {
        std::vector<Neighbour> kept;
        for (const Neighbour& q : nb)
          if (input.normals[i].dot(input.normals[static_cast<std::size_t>(q.index)]) > params.compatibility_gate_cos) kept.push_back(q);
        if (kept.size() >= 3) nb.swap(kept);
      }
      Local& L = local[i];
      if (params.remove_outliers) {
        double s = 0;
        for (const Neighbour& q : plain) {
          s += std::sqrt(q.distance_sq_mm2);
          L.knn.push_back(q.index);
        }
        L.mean_knn_distance_mm = plain.empty() ? 0.0 : s / static_cast<double>(plain.size());
      }
      L.neighbours.reserve(nb.size());
      double mu = 0;
      for (const Neighbour& q : nb) {
        L.neighbours.push_back(q.index);
        mu += std::sqrt(q.distance_sq_mm2);
      }
      if (nb.empty()) return;
      mu /= static_cast<double>(nb.size());
      L.mean_distance_mm = mu;
      // Weighted centroid and outer-product covariance (§6.1), point i included with g = 1.
      const Eigen::Vector3d& pi = work.points[i];
      double wsum = 1.0;
      Eigen::Vector3d centroid = pi;
      std::vector<double> w(nb.size());
      for (std::size_t a = 0; a < nb.size(); ++a) {
        w[a] = mu > 0 ? std::exp(-nb[a].distance_sq_mm2 / (mu * mu)) : 1.0;
        centroid += w[a] * work.points[static_cast<std::size_t>(nb[a].index)];
        wsum += w[a];
      }
      centroid /= wsum;
      Eigen::Matrix3d C = (pi - centroid) * (pi - centroid).transpose();
      for (std::size_t a = 0; a < nb.size(); ++a) {
        const Eigen::Vector3d d = work.points[static_cast<std::size_t>(nb[a].index)] - centroid;
        C += w[a] * d * d.transpose();
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
      es.compute(C);  // iterative path: accurate in the near-degenerate case (§6.1)
      for (int e = 0; e < 3; ++e) L.lambda[e] = std::max(es.eigenvalues()[e], 0.0);
      L.normal = es.eigenvectors().col(0).normalized();
    });
  }

  // Outliers (§6.2).
  std::vector<char> remove(n, 0);
  if (params.remove_outliers && n > 0) {
    // Test (a) on the ratio of a point's mean kNN distance to the median of its neighbours'
    // ones: gap and cap samples are deliberately sparser than contour points and sparser far
    // from the contours (sample_stride_px), so a global distance statistic would flag them.
    std::vector<double> ratio(n, 1.0);
    for (std::size_t i = 0; i < n; ++i) {
      std::vector<double> mj;
      for (int j : local[i].knn) mj.push_back(local[static_cast<std::size_t>(j)].mean_knn_distance_mm);
      const double med = median(mj);
      if (med > 0) ratio[i] = local[i].mean_knn_distance_mm / med;
    }
    const double med = median(ratio);
    std::vector<double> dev(n);
    for (std::size_t i = 0; i < n; ++i) dev[i] = std::abs(ratio[i] - med);
    const double mad = median(dev);
    // Floor 2: the ratio distribution of a clean cloud is narrow (MAD ~ 0.05), so the MAD rule
    // alone flags the ends of sampling-density transitions; an isolated point has ratio >> 2.
    const double limit = std::max(med + params.outlier_mad_factor * 1.4826 * mad, 2.0 * med);
    for (std::size_t i = 0; i < n; ++i)
      if (ratio[i] > limit) {
        remove[i] = 1;
        ++result.report.outliers_distance;
      }
    for (std::size_t i = 0; i < n; ++i) {
      const double sum = local[i].lambda[0] + local[i].lambda[1] + local[i].lambda[2];
      if (!remove[i] && sum > 0 && local[i].lambda[0] / sum > params.max_surface_variation) {
        remove[i] = 1;
        ++result.report.outliers_variation;
      }
    }
  }

  // Unreliable (line-like) neighbourhoods and orientation (§6.3).
  enum : char { kNone = 0, kConfident = 1 };
  std::vector<char> state(n, kNone);
  std::vector<Eigen::Vector3d> normal(n);
  std::size_t unreliable = 0, by_field = 0, by_prev = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (remove[i]) continue;
    Eigen::Vector3d nn = local[i].normal;
    const Eigen::Vector3d g = field ? field->outward(work.points[i]) : Eigen::Vector3d::Zero();
    if (local[i].lambda[1] < params.unreliable_ratio * local[i].lambda[2]) {
      ++unreliable;
      if (g.squaredNorm() > 0) nn = g;
      else if (has_prev) nn = input.normals[i];
    }
    if (g.squaredNorm() > 0 && std::abs(nn.dot(g)) >= params.ambiguous_cos) {
      if (nn.dot(g) < 0) nn = -nn;
      state[i] = kConfident;
      ++by_field;
    } else if (has_prev && std::abs(nn.dot(input.normals[i])) >= params.ambiguous_cos) {
      if (nn.dot(input.normals[i]) < 0) nn = -nn;
      state[i] = kConfident;
      ++by_prev;
    }
    normal[i] = nn;
  }
  // Minimum-spanning-tree propagation (Hoppe et al. 1992) from confident points, edge cost
  // 1 - |n_i · n_j| over the neighbourhood graph (made symmetric).
  std::vector<std::vector<int>> adj(n);
  for (std::size_t i = 0; i < n; ++i)
    for (int j : local[i].neighbours) {
      adj[i].push_back(j);
      adj[static_cast<std::size_t>(j)].push_back(static_cast<int>(i));
    }
  using Item = std::pair<double, std::pair<int, int>>;  // cost, (from, to)
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> pq;
  for (std::size_t i = 0; i < n; ++i)
    if (state[i] == kConfident)
      for (int j : adj[i])
        if (!remove[static_cast<std::size_t>(j)] && state[static_cast<std::size_t>(j)] == kNone)
          pq.push({1.0 - std::abs(normal[i].dot(normal[static_cast<std::size_t>(j)])), {static_cast<int>(i), j}});
  std::size_t by_prop = 0;
  while (!pq.empty()) {
    const auto [cost, e] = pq.top();
    pq.pop();
    const std::size_t to = static_cast<std::size_t>(e.second);
    if (state[to] != kNone) continue;
    if (normal[to].dot(normal[static_cast<std::size_t>(e.first)]) < 0) normal[to] = -normal[to];
    state[to] = 2;
    ++by_prop;
    for (int j : adj[to])
      if (!remove[static_cast<std::size_t>(j)] && state[static_cast<std::size_t>(j)] == kNone)
        pq.push({1.0 - std::abs(normal[to].dot(normal[static_cast<std::size_t>(j)])), {static_cast<int>(to), j}});
  }

  PointCloud& out = result.cloud;
  for (std::size_t i = 0; i < n; ++i) {
    if (remove[i]) continue;
    if (state[i] == kNone) ++result.report.unoriented;
    result.kept.push_back(i);
    out.points.push_back(input.points[i]);
    out.normals.push_back(normal[i]);
    out.slice.push_back(work.slice[i]);
    out.source.push_back(work.source[i]);
  }
  result.report.unreliable = unreliable;
  result.report.oriented_by_field = by_field;
  result.report.oriented_by_previous = by_prev;
  result.report.oriented_by_propagation = by_prop;
  result.report.points_out = out.size();
  result.report.seconds = clock.seconds();
  return result;
}

}  // namespace ctmesh::pointcloud
