#include "pointcloud/blur.h"

#include "core/errors.h"
#include "core/timer.h"
#include "pointcloud/height_fit.h"
#include "pointcloud/knn.h"

#include <nlohmann/json.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace ctmesh::pointcloud {
namespace {

constexpr std::size_t kMinNeighbours = 10;  // a quadric has 6 coefficients: leave room for noise

/// The compatible neighbourhood of a point and the mean curvature of its height fit.
struct PointFit {
  bool ok = false;
  double h_per_mm = 0;                 // mean curvature, positive where convex seen from outside
  std::vector<std::size_t> neighbours;  // within fit_radius_mm, compatible normals (the point too)
  std::vector<double> weights;          // Gaussian of width fit_radius_mm / 2
};

PointFit fit_curvature(const PointCloud& cloud, const KdTree& tree, std::size_t i, const BlurParams& prm) {
  const Eigen::Vector3d& p = cloud.points[i];
  const Eigen::Vector3d& n = cloud.normals[i];
  const double s = prm.fit_radius_mm;
  const double inv_w2 = 1.0 / (2.0 * 0.25 * s * s);
  PointFit out;
  for (const Neighbour& q : tree.radius(p, s)) {
    const std::size_t j = static_cast<std::size_t>(q.index);
    if (cloud.normals[j].dot(n) <= prm.compatibility_cos) continue;
    out.neighbours.push_back(j);
    out.weights.push_back(std::exp(-q.distance_sq_mm2 * inv_w2));
  }
  if (out.neighbours.size() < kMinNeighbours) return out;
  const LocalFit f = fit_height(cloud, out.neighbours, out.weights, p, n, s);
  out.ok = f.valid && std::isfinite(f.mean_curvature());
  out.h_per_mm = out.ok ? f.mean_curvature() : 0.0;
  return out;
}

}  // namespace

void BlurParams::validate() const {
  auto bad = [](const std::string& f, double v, const char* rule) {
    throw InvalidParameter("BlurParams." + f + " = " + std::to_string(v) + ": must be " + rule);
  };
  if (!(std::isfinite(psf_sigma_mm) && psf_sigma_mm >= 0)) bad("psf_sigma_mm", psf_sigma_mm, "finite and >= 0");
  if (!(std::isfinite(fit_radius_mm) && fit_radius_mm > 0)) bad("fit_radius_mm", fit_radius_mm, "finite and > 0");
  if (!(compatibility_cos >= -1 && compatibility_cos < 1)) bad("compatibility_cos", compatibility_cos, "in [-1, 1)");
  if (!(std::isfinite(max_shift_mm) && max_shift_mm > 0)) bad("max_shift_mm", max_shift_mm, "finite and > 0");
}

BlurResult compensate_blur(const PointCloud& input, const BlurParams& params) {
  params.validate();
  Stopwatch clock;
  BlurResult res;
  res.cloud = input;
  BlurReport& rep = res.report;
  rep.psf_sigma_mm = params.psf_sigma_mm;
  rep.points = input.size();
  if (params.psf_sigma_mm == 0.0 || input.size() == 0) {
    rep.seconds = clock.seconds();
    return res;
  }
  if (!input.has_normals()) throw InvalidInput("compensate_blur: the point cloud has no normals");
  rep.run = true;
  const KdTree tree(input.points);
  const double s2 = params.psf_sigma_mm * params.psf_sigma_mm;
  std::vector<PointFit> fits(input.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, input.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) fits[i] = fit_curvature(input, tree, i, params);
  });
  // The fitted H is noisy (the points carry the image noise); its Gaussian average over the
  // same compatible neighbourhood is what moves the points, so that the shift adds no roughness.
  std::vector<double> smooth(input.size(), 0.0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, input.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      if (!fits[i].ok) continue;
      double sw = 0, sh = 0;
      for (std::size_t m = 0; m < fits[i].neighbours.size(); ++m) {
        const PointFit& fj = fits[fits[i].neighbours[m]];
        if (!fj.ok) continue;
        sw += fits[i].weights[m];
        sh += fits[i].weights[m] * fj.h_per_mm;
      }
      smooth[i] = sh / sw;  // sw > 0: i itself is in the sum
    }
  });
  double h_sum = 0, shift_sum = 0;
  std::size_t fitted = 0;
  for (std::size_t i = 0; i < input.size(); ++i) {
    if (!fits[i].ok) {
      ++rep.fits_failed;
      continue;
    }
    ++fitted;
    h_sum += smooth[i];
    double shift = s2 * smooth[i];
    if (std::abs(shift) > params.max_shift_mm) {
      shift = std::copysign(params.max_shift_mm, shift);
      ++rep.shifts_clamped;
    }
    res.cloud.points[i] = input.points[i] + shift * input.normals[i];
    shift_sum += shift;
    rep.max_abs_shift_mm = std::max(rep.max_abs_shift_mm, std::abs(shift));
  }
  if (fitted > 0) {
    rep.mean_curvature_mean_per_mm = h_sum / static_cast<double>(fitted);
    rep.mean_shift_mm = shift_sum / static_cast<double>(fitted);
  }
  rep.seconds = clock.seconds();
  return res;
}

nlohmann::json to_json(const BlurReport& r) {
  return {{"run", r.run},
          {"psf_sigma_mm", r.psf_sigma_mm},
          {"points", r.points},
          {"fits_failed", r.fits_failed},
          {"shifts_clamped", r.shifts_clamped},
          {"mean_curvature_mean_per_mm", r.mean_curvature_mean_per_mm},
          {"mean_shift_mm", r.mean_shift_mm},
          {"max_abs_shift_mm", r.max_abs_shift_mm},
          {"seconds", r.seconds}};
}

}  // namespace ctmesh::pointcloud
