#include "pointcloud/bilateral.h"

#include "core/errors.h"
#include "core/stats.h"
#include "core/timer.h"

#include <nlohmann/json.hpp>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <string>

namespace ctmesh::pointcloud {

void BilateralParams::validate() const {
  neighbourhood.validate();
  normals.validate();
  auto bad = [](const std::string& f, double v) {
    throw InvalidParameter("BilateralParams." + f + " out of range, got " + std::to_string(v));
  };
  if (!(sigma_c_mm > 0) || !std::isfinite(sigma_c_mm)) bad("sigma_c_mm (must be > 0)", sigma_c_mm);
  if (!(sigma_s_mm > 0) || !std::isfinite(sigma_s_mm)) bad("sigma_s_mm (must be > 0)", sigma_s_mm);
  if (passes < 0) bad("passes (must be >= 0)", passes);
  if (!(compatibility_gate_cos >= -1 && compatibility_gate_cos <= 1)) bad("compatibility_gate_cos (must be in [-1, 1])", compatibility_gate_cos);
  if (!(max_step_mm > 0)) bad("max_step_mm (must be > 0)", max_step_mm);
  if (!(noise_reference_mm > 0) || !std::isfinite(noise_reference_mm))
    bad("noise_reference_mm (must be > 0)", noise_reference_mm);
}

nlohmann::json to_json(const BilateralReport& r) {
  return {{"passes", r.passes}, {"points", r.points}, {"points_moved", r.points_moved},
          {"steps_clamped", r.steps_clamped}, {"mean_displacement_mm", r.mean_displacement_mm},
          {"max_displacement_mm", r.max_displacement_mm},
          {"mean_signed_displacement_mm", r.mean_signed_displacement_mm}, {"noise_mm", r.noise_mm},
          {"strength", r.strength}, {"seconds", r.seconds}};
}

BilateralResult bilateral_filter(const PointCloud& input, const OrientationField* field, const BilateralParams& params) {
  params.validate();
  Stopwatch clock;
  if (!input.has_normals() && input.size() > 0)
    throw InvalidInput("bilateral_filter: the point cloud has no normals (run estimate_normals first)");
  BilateralResult result;
  result.cloud = input;
  PointCloud& cloud = result.cloud;
  const std::size_t n = cloud.size();
  if (cloud.slice.size() != n) cloud.slice.assign(n, -1);
  if (cloud.source.size() != n) cloud.source.assign(n, PointSource::contour);
  const bool compensated = params.mode == BilateralParams::Mode::compensated;
  const double inv2c = 1.0 / (2.0 * params.sigma_c_mm * params.sigma_c_mm);
  const double inv2s = 1.0 / (2.0 * params.sigma_s_mm * params.sigma_s_mm);
  std::atomic<std::size_t> clamped{0};

  for (int pass = 0; pass < params.passes && n > 0; ++pass) {
    const KdTree tree(cloud.points);
    std::vector<double> step(n, 0.0), spread2(n, 0.0);
    tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
      const Eigen::Vector3d& p = cloud.points[i];
      const Eigen::Vector3d& ni = cloud.normals[i];
      const std::vector<Neighbour> nb = params.use_ball ? tree.radius(p, 2.0 * params.sigma_c_mm, static_cast<int>(i))
                                                         : neighbourhood(cloud, tree, static_cast<int>(i), params.neighbourhood);
      double num = 0, num2 = 0, den = 0;
      for (const Neighbour& q : nb) {
        const std::size_t j = static_cast<std::size_t>(q.index);
        const Eigen::Vector3d& nj = cloud.normals[j];
        if (ni.dot(nj) <= params.compatibility_gate_cos) continue;
        const Eigen::Vector3d d = cloud.points[j] - p;
        const double h = compensated ? 0.5 * (ni + nj).dot(d) : ni.dot(d);
        const double w = std::exp(-q.distance_sq_mm2 * inv2c) * std::exp(-h * h * inv2s);
        num += w * h;
        num2 += w * h * h;
        den += w;
      }
      if (den > 0) {
        step[i] = num / den;
        spread2[i] = std::max(num2 / den - step[i] * step[i], 0.0);
      }
    });
    // The noise this pass sees, and the strength it takes from it.
    double lambda = 1.0, noise = 0.0;
    {
      std::vector<double> s2;
      for (std::size_t i = 0; i < n; ++i)
        if (cloud.source[i] == PointSource::contour) s2.push_back(spread2[i]);
      noise = std::sqrt(median(s2.empty() ? spread2 : std::move(s2)));
      if (params.adaptive_strength && compensated) {
        const double r2 = params.noise_reference_mm * params.noise_reference_mm;
        lambda = noise * noise / (noise * noise + r2);
      }
    }
    result.report.noise_mm.push_back(noise);
    result.report.strength.push_back(lambda);
    std::vector<Eigen::Vector3d> moved(n);
    tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
      const Eigen::Vector3d& p = cloud.points[i];
      const Eigen::Vector3d& ni = cloud.normals[i];
      double d = lambda * step[i];
      if (std::abs(d) > params.max_step_mm) {
        d = std::copysign(params.max_step_mm, d);
        clamped.fetch_add(1, std::memory_order_relaxed);
      }
      moved[i] = p + d * ni;
      // Closing samples keep their height (*measured* before: 0.25 mm beyond the slab, the step
      // limit, at the rims).
      if (is_closing_sample(cloud.source[i])) moved[i].z() = p.z();
    });
    cloud.points.swap(moved);
    // Re-estimate and re-orient the normals from the moved points (§7.2), keeping the sign of
    // the previous normals and the compatibility gate; never drop points here.
    NormalParams np = params.normals;
    np.remove_outliers = false;
    np.compatibility_gate_cos = params.compatibility_gate_cos;
    NormalResult nr = estimate_normals(cloud, field, np);
    cloud.normals = std::move(nr.cloud.normals);
    result.report.passes = pass + 1;
  }

  BilateralReport& r = result.report;
  r.points = n;
  r.steps_clamped = clamped.load();
  double sum = 0, sum_signed = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = cloud.points[i] - input.points[i];
    const double len = d.norm();
    if (len > 0) ++r.points_moved;
    sum += len;
    sum_signed += d.dot(input.normals[i]);
    r.max_displacement_mm = std::max(r.max_displacement_mm, len);
  }
  if (n > 0) {
    r.mean_displacement_mm = sum / static_cast<double>(n);
    r.mean_signed_displacement_mm = sum_signed / static_cast<double>(n);
  }
  r.seconds = clock.seconds();
  return result;
}

}  // namespace ctmesh::pointcloud
