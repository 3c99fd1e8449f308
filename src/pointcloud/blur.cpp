#include "pointcloud/blur.h"
#include "core/stats.h"

#include "core/errors.h"
#include "core/timer.h"
#include "pointcloud/height_fit.h"
#include "pointcloud/knn.h"

#include <nlohmann/json.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace ctmesh::pointcloud {
namespace {

constexpr std::size_t kMinNeighbours = 10;  // a quadric has 6 coefficients: leave room for noise

/// The mean curvature of a point's height fit and the blur's displacement.
struct PointFit {
  bool ok = false;
  double h_per_mm = 0;                 // mean curvature, positive where convex seen from outside
  double shift_mm = 0;                 // ½ tr(Σ_t II): the blur's inward displacement of the edge
};

/// Squared distance as the kd-tree computes it (nanoflann's L2_Simple_Adaptor: the squared
/// differences summed over x, y, z in this order), so that the weights below are the same in
/// both passes of compensate_blur() and equal to those from the query's own distances.
double squared_distance_mm2(const Eigen::Vector3d& q, const Eigen::Vector3d& p) {
  double r = 0.0;
  for (int c = 0; c < 3; ++c) {
    const double d = q[c] - p[c];
    r += d * d;
  }
  return r;
}

/// Gaussian weight of width fit_radius_mm / 2 of neighbour j of point i.
double fit_weight(const PointCloud& cloud, std::size_t i, std::size_t j, double inv_w2) {
  return std::exp(-squared_distance_mm2(cloud.points[i], cloud.points[j]) * inv_w2);
}

/// 1 / (2 (fit_radius_mm / 2)^2).
double inverse_width2(const BlurParams& prm) { return 1.0 / (2.0 * 0.25 * prm.fit_radius_mm * prm.fit_radius_mm); }

/// The compatible neighbourhood of a point (within fit_radius_mm, normals within
/// compatibility_cos; the point too), nearest first, into `neighbours`, and their weights.
/// The second pass of compensate_blur() takes the same neighbours from 4-byte indices kept per
/// point and recomputes their weights: kept as size_t and double (16 bytes a neighbour, ~140
/// neighbours at 0.35 mm pixels) they took 1.8 GB for the 824k points of issue 26's many-part
/// phantom; a second radius query instead doubled the stage's time.
void compatible_neighbours(const PointCloud& cloud, const KdTree& tree, std::size_t i, const BlurParams& prm,
                           std::vector<std::size_t>& neighbours, std::vector<double>& weights) {
  const Eigen::Vector3d& n = cloud.normals[i];
  const double inv_w2 = inverse_width2(prm);
  neighbours.clear();
  weights.clear();
  for (const Neighbour& q : tree.radius(cloud.points[i], prm.fit_radius_mm)) {
    const std::size_t j = static_cast<std::size_t>(q.index);
    if (cloud.normals[j].dot(n) <= prm.compatibility_cos) continue;
    neighbours.push_back(j);
    weights.push_back(fit_weight(cloud, i, j, inv_w2));
  }
}

PointFit fit_curvature(const PointCloud& cloud, std::size_t i, const BlurParams& prm, const Eigen::Matrix3d& cov,
                       const std::vector<std::size_t>& neighbours, const std::vector<double>& weights) {
  PointFit out;
  if (neighbours.size() < kMinNeighbours) return out;
  const LocalFit f = fit_height(cloud, neighbours, weights, cloud.points[i], cloud.normals[i], prm.fit_radius_mm);
  out.ok = f.valid && std::isfinite(f.mean_curvature());
  if (!out.ok) return out;
  out.h_per_mm = f.mean_curvature();
  Eigen::Matrix<double, 3, 2> t;
  t << f.t1, f.t2;
  const Eigen::Matrix2d cov_t = t.transpose() * cov * t;
  out.shift_mm = 0.5 * (cov_t.cwiseProduct(f.second_fundamental_form())).sum();
  return out;
}

}  // namespace

void BlurParams::validate() const {
  auto bad = [](const std::string& f, double v, const char* rule) {
    throw InvalidParameter("BlurParams." + f + " = " + std::to_string(v) + ": must be " + rule);
  };
  if (!(std::isfinite(psf_sigma_mm) && psf_sigma_mm >= 0)) bad("psf_sigma_mm", psf_sigma_mm, "finite and >= 0");
  if (!std::isfinite(psf_sigma_axial_mm)) bad("psf_sigma_axial_mm", psf_sigma_axial_mm, "finite (< 0: as psf_sigma_mm)");
  if (!(std::isfinite(slice_thickness_mm) && slice_thickness_mm >= 0)) bad("slice_thickness_mm", slice_thickness_mm, "finite and >= 0");
  if (!(std::isfinite(fit_radius_mm) && fit_radius_mm > 0)) bad("fit_radius_mm", fit_radius_mm, "finite and > 0");
  if (!(compatibility_cos >= -1 && compatibility_cos < 1)) bad("compatibility_cos", compatibility_cos, "in [-1, 1)");
  if (!(std::isfinite(max_shift_mm) && max_shift_mm > 0)) bad("max_shift_mm", max_shift_mm, "finite and > 0");
}

BlurParams blur_params_for_grid(BlurParams params, const Grid& grid, bool slice_profile) {
  const double step = grid.mean_slice_step_mm();
  params.fit_radius_mm =
      std::max({params.fit_radius_mm, 3.0 * std::max(grid.spacing_x_mm, grid.spacing_y_mm), 1.5 * step});
  if (!slice_profile) params.slice_thickness_mm = 0.0;
  else if (params.slice_thickness_mm == 0.0) params.slice_thickness_mm = step;
  return params;
}

BlurResult compensate_blur(const PointCloud& input, const BlurParams& params) {
  params.validate();
  Stopwatch clock;
  BlurResult res;
  res.cloud = input;
  BlurReport& rep = res.report;
  rep.psf_sigma_mm = params.psf_sigma_mm;
  const double axial = params.psf_sigma_axial_mm < 0 ? params.psf_sigma_mm : params.psf_sigma_axial_mm;
  rep.psf_sigma_axial_mm = axial;
  rep.slice_thickness_mm = params.slice_thickness_mm;
  const double var_axial = axial * axial + params.slice_thickness_mm * params.slice_thickness_mm / 12.0;
  rep.sigma_axial_total_mm = std::sqrt(var_axial);
  rep.points = input.size();
  if ((params.psf_sigma_mm == 0.0 && var_axial == 0.0) || input.size() == 0) {
    rep.seconds = clock.seconds();
    return res;
  }
  if (!input.has_normals()) throw InvalidInput("compensate_blur: the point cloud has no normals");
  rep.run = true;
  const KdTree tree(input.points);
  const Eigen::Matrix3d cov = Eigen::Vector3d(params.psf_sigma_mm * params.psf_sigma_mm,
                                              params.psf_sigma_mm * params.psf_sigma_mm, var_axial).asDiagonal();
  if (input.size() > std::numeric_limits<std::uint32_t>::max())
    throw InvalidInput("compensate_blur: more than 2^32 points");
  std::vector<PointFit> fits(input.size());
  std::vector<std::vector<std::uint32_t>> kept(input.size());  // the neighbours of the fitted points
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, input.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<std::size_t> neighbours;
    std::vector<double> weights;
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      compatible_neighbours(input, tree, i, params, neighbours, weights);
      fits[i] = fit_curvature(input, i, params, cov, neighbours, weights);
      if (fits[i].ok) kept[i].assign(neighbours.begin(), neighbours.end());
    }
  });
  // The fitted curvature is noisy (the points carry the image noise); the Gaussian average of
  // the shift over the same compatible neighbourhood is what moves the points, so that the
  // shift adds no roughness.
  std::vector<double> smooth(input.size(), 0.0), smooth_h(input.size(), 0.0);
  const double inv_w2 = inverse_width2(params);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, input.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      if (!fits[i].ok) continue;
      double sw = 0, sd = 0, sh = 0;
      for (const std::uint32_t j : kept[i]) {
        const PointFit& fj = fits[j];
        if (!fj.ok) continue;
        const double w = fit_weight(input, i, j, inv_w2);
        sw += w;
        sd += w * fj.shift_mm;
        sh += w * fj.h_per_mm;
      }
      smooth[i] = sd / sw;  // sw > 0: i itself is in the sum
      smooth_h[i] = sh / sw;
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
    h_sum += smooth_h[i];
    double shift = smooth[i];
    if (std::abs(shift) > params.max_shift_mm) {
      shift = std::copysign(params.max_shift_mm, shift);
      ++rep.shifts_clamped;
    }
    res.cloud.points[i] = input.points[i] + shift * input.normals[i];
    // Closing samples keep their height, as in the bilateral filter (else the optimisation's cap
    // clamp, derived from the cloud, is lost: vertices 3.6 mm beyond headsq's slab).
    if (i < input.source.size() && is_closing_sample(input.source[i])) res.cloud.points[i].z() = input.points[i].z();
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
          {"psf_sigma_axial_mm", r.psf_sigma_axial_mm},
          {"slice_thickness_mm", r.slice_thickness_mm},
          {"sigma_axial_total_mm", r.sigma_axial_total_mm},
          {"points", r.points},
          {"fits_failed", r.fits_failed},
          {"shifts_clamped", r.shifts_clamped},
          {"mean_curvature_mean_per_mm", r.mean_curvature_mean_per_mm},
          {"mean_shift_mm", r.mean_shift_mm},
          {"max_abs_shift_mm", r.max_abs_shift_mm},
          {"seconds", r.seconds}};
}


void PsfEstimateParams::validate() const {
  auto bad = [](const std::string& f, double v, const char* rule) {
    throw InvalidParameter("PsfEstimateParams." + f + " = " + std::to_string(v) + ": must be " + rule);
  };
  if (!(std::isfinite(half_length_mm) && half_length_mm > 0)) bad("half_length_mm", half_length_mm, "finite and > 0");
  if (max_profiles < 1) bad("max_profiles", 0, ">= 1");
  if (!(std::isfinite(min_contrast) && min_contrast >= 0)) bad("min_contrast", min_contrast, "finite and >= 0");
  if (!(in_plane_max_nz > 0 && in_plane_max_nz <= 1)) bad("in_plane_max_nz", in_plane_max_nz, "in (0, 1]");
}

namespace {

struct StepFit {
  bool ok = false;
  double sigma_mm = 0;
};

/// Least-squares fit of y(t) = lo + (hi - lo) Φ(-(t - t0)/σ) (bright inside, t < 0) by
/// Levenberg–Marquardt from lo, hi = the mean of the outer / inner fifth, t0 = 0, σ = 0.5 mm.
StepFit fit_step(const std::vector<double>& t, const std::vector<double>& y, const PsfEstimateParams& prm,
                 double half_len) {
  const std::size_t m = t.size(), tail = std::max<std::size_t>(2, m / 5);
  double lo = 0, hi = 0;
  for (std::size_t q = 0; q < tail; ++q) {
    hi += y[q] / static_cast<double>(tail);
    lo += y[m - 1 - q] / static_cast<double>(tail);
  }
  if (!(hi - lo > prm.min_contrast)) return {};
  Eigen::Vector4d x(lo, hi, 0.0, 0.5);  // lo, hi, t0, σ
  constexpr double kInvSqrt2 = 0.70710678118654752, kInvSqrtPi = 0.56418958354775629;
  auto cost = [&](const Eigen::Vector4d& v, Eigen::Matrix4d* jtj, Eigen::Vector4d* jtr) {
    double c = 0;
    if (jtj) jtj->setZero();
    if (jtr) jtr->setZero();
    for (std::size_t q = 0; q < m; ++q) {
      const double u = (t[q] - v[2]) * kInvSqrt2 / v[3];
      const double phi = 0.5 * std::erfc(u);  // Φ(-(t - t0)/σ)
      const double r = v[0] + (v[1] - v[0]) * phi - y[q];
      c += r * r;
      if (!jtj) continue;
      const double g = kInvSqrtPi * std::exp(-u * u);  // -dΦ/du
      const Eigen::Vector4d j(1 - phi, phi, (v[1] - v[0]) * g * kInvSqrt2 / v[3], (v[1] - v[0]) * g * u / v[3]);
      *jtj += j * j.transpose();
      *jtr += j * r;
    }
    return c;
  };
  double lambda = 1e-3;
  Eigen::Matrix4d jtj;
  Eigen::Vector4d jtr;
  double c = cost(x, &jtj, &jtr);
  bool converged = false;
  for (int it = 0; it < 50 && !converged; ++it) {
    Eigen::Matrix4d a = jtj;
    a.diagonal() *= 1 + lambda;
    const Eigen::Vector4d step = a.ldlt().solve(-jtr);
    Eigen::Vector4d next = x + step;
    next[3] = std::max(next[3], 0.25 * x[3]);  // σ stays positive
    const double cn = cost(next, nullptr, nullptr);
    if (std::isfinite(cn) && cn < c) {
      converged = (c - cn) < 1e-10 * c + 1e-12 || step.tail<2>().norm() < 1e-6;
      x = next;
      c = cost(x, &jtj, &jtr);
      lambda = std::max(lambda * 0.3, 1e-9);
    } else {
      lambda *= 10;
      if (lambda > 1e8) converged = true;
    }
  }
  StepFit f;
  // In range: a real step (contrast), centred near the point, σ resolvable by the profile.
  f.ok = x[1] - x[0] > prm.min_contrast && std::abs(x[2]) < 0.5 * half_len && x[3] < 0.75 * half_len;
  f.sigma_mm = x[3];
  return f;
}

}  // namespace

PsfEstimate estimate_psf(const Volume& volume, const PointCloud& cloud, const PsfEstimateParams& params) {
  params.validate();
  Stopwatch clock;
  PsfEstimate est;
  if (cloud.size() == 0 || !cloud.has_normals()) {
    est.seconds = clock.seconds();
    return est;
  }
  const std::size_t stride = std::max<std::size_t>(1, (cloud.size() + params.max_profiles - 1) / params.max_profiles);
  std::vector<std::size_t> chosen;
  for (std::size_t i = 0; i < cloud.size(); i += stride) chosen.push_back(i);
  est.profiles = chosen.size();
  // Raw voxel values, not interpolated ones (bilinear interpolation widens a profile: +6 % at
  // σ 0.4 mm on 0.352 mm pixels, *measured*): the voxels of the point's slice in a strip one
  // pixel either side of the normal's line, at their distance t along the normal.
  const Grid& g = volume.grid;
  const double px = std::max(g.spacing_x_mm, g.spacing_y_mm);
  const double half_len = std::max(params.half_length_mm, 4.0 * px), half_width = px;
  std::vector<double> sigma(chosen.size(), -1.0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, chosen.size(), 64), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<std::pair<double, double>> samples;
    std::vector<double> t, y;
    for (std::size_t c = r.begin(); c != r.end(); ++c) {
      const std::size_t i = chosen[c];
      const int k = cloud.slice.size() == cloud.size() ? cloud.slice[i] : -1;
      if (k < 0 || k >= g.nz) continue;  // gap and cap samples lie between slices
      const Eigen::Vector3d& n = cloud.normals[i];
      if (std::abs(n.z()) > params.in_plane_max_nz) continue;
      const Eigen::Vector2d p(cloud.points[i].x(), cloud.points[i].y());
      const Eigen::Vector2d d = Eigen::Vector2d(n.x(), n.y()).normalized();
      const double reach = half_len + half_width;
      const int i0 = std::max(0, static_cast<int>(std::floor((p.x() - reach) / g.spacing_x_mm)));
      const int i1 = std::min(g.nx - 1, static_cast<int>(std::ceil((p.x() + reach) / g.spacing_x_mm)));
      const int j0 = std::max(0, static_cast<int>(std::floor((p.y() - reach) / g.spacing_y_mm)));
      const int j1 = std::min(g.ny - 1, static_cast<int>(std::ceil((p.y() + reach) / g.spacing_y_mm)));
      samples.clear();
      for (int jj = j0; jj <= j1; ++jj)
        for (int ii = i0; ii <= i1; ++ii) {
          const Eigen::Vector2d q = Eigen::Vector2d(ii * g.spacing_x_mm, jj * g.spacing_y_mm) - p;
          const double along = q.dot(d), across = std::abs(q.x() * d.y() - q.y() * d.x());
          if (across > half_width || std::abs(along) > half_len) continue;
          samples.emplace_back(along, volume.at(ii, jj, k));
        }
      // Profiles cut by the grid border are left out.
      const bool clipped = (p.x() - half_len < 0 || p.y() - half_len < 0 || p.x() + half_len > (g.nx - 1) * g.spacing_x_mm ||
                 p.y() + half_len > (g.ny - 1) * g.spacing_y_mm);
      if (clipped || samples.size() < 12) continue;
      std::sort(samples.begin(), samples.end());
      t.clear();
      y.clear();
      for (const auto& [a, v] : samples) {
        t.push_back(a);
        y.push_back(v);
      }
      const StepFit f = fit_step(t, y, params, half_len);
      if (f.ok) sigma[c] = f.sigma_mm;
    }
  });
  std::vector<double> fitted;
  for (std::size_t c = 0; c < chosen.size(); ++c)
    if (sigma[c] > 0) fitted.push_back(sigma[c]);
  est.fitted = fitted.size();
  if (fitted.size() >= kMinPsfProfiles) {
    est.sigma_mm = median(fitted);
    // A step sharper than the pixel comes out as the pixel's own box, σ ≈ 0.29 pixel: below
    // 0.4 pixel the blur is not resolved (and its shift negligible).
    est.resolved = est.sigma_mm >= 0.4 * std::min(g.spacing_x_mm, g.spacing_y_mm);
    est.ok = est.resolved;
    for (double& v : fitted) v = std::abs(v - est.sigma_mm);
    est.sigma_mad_mm = median(fitted);
    const double w = g.mean_slice_step_mm(), pm = 0.5 * (g.spacing_x_mm + g.spacing_y_mm);
    est.sigma_axial_mm = std::sqrt(est.sigma_mm * est.sigma_mm + std::max(0.0, w * w - pm * pm) / 12.0);
  }
  est.seconds = clock.seconds();
  return est;
}

nlohmann::json to_json(const PsfEstimate& e) {
  return {{"ok", e.ok},
          {"resolved", e.resolved},
          {"sigma_mm", e.sigma_mm},
          {"sigma_mad_mm", e.sigma_mad_mm},
          {"sigma_axial_mm", e.sigma_axial_mm},
          {"profiles", e.profiles},
          {"fitted", e.fitted},
          {"seconds", e.seconds}};
}

}  // namespace ctmesh::pointcloud
