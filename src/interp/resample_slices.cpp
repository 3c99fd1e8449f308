// Shape-based interpolation between thick slices (resample_slices.h). Every output value
// depends only on the input, computed per slice / per output slice in parallel: deterministic.
#include "interp/resample_slices.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>

#include "core/errors.h"

#include <Eigen/Core>

namespace ctmesh::interp {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// 1-D squared distance transform with feature indices (Felzenszwalb & Huttenlocher 2012):
// d[q] = min_p (q − p)² w² + f[p], arg[q] = feat[argmin p].
void edt_1d(const std::vector<double>& f, const std::vector<int>& feat, std::vector<double>& d, std::vector<int>& arg,
            double w, std::vector<int>& v, std::vector<double>& z) {
  const int n = static_cast<int>(f.size());
  const auto at = [&](int p) { return f[static_cast<std::size_t>(p)] + p * p * w * w; };
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (!std::isfinite(f[static_cast<std::size_t>(q)])) continue;
    double s = -kInf;
    while (k >= 0) {
      const int p = v[static_cast<std::size_t>(k)];
      s = (at(q) - at(p)) / (2.0 * w * w * (q - p));
      if (s <= z[static_cast<std::size_t>(k)]) {
        --k;
        continue;
      }
      break;
    }
    if (k < 0) s = -kInf;
    ++k;
    v[static_cast<std::size_t>(k)] = q;
    z[static_cast<std::size_t>(k)] = s;
    z[static_cast<std::size_t>(k + 1)] = kInf;
  }
  if (k < 0) {
    std::fill(d.begin(), d.end(), kInf);
    std::fill(arg.begin(), arg.end(), -1);
    return;
  }
  int j = 0;
  for (int q = 0; q < n; ++q) {
    while (z[static_cast<std::size_t>(j + 1)] < q) ++j;
    const int p = v[static_cast<std::size_t>(j)];
    d[static_cast<std::size_t>(q)] = (q - p) * (q - p) * w * w + f[static_cast<std::size_t>(p)];
    arg[static_cast<std::size_t>(q)] = feat[static_cast<std::size_t>(p)];
  }
}

struct SliceDistance {
  std::vector<float> d;            // signed in-plane distance, mm, negative inside, |d| <= cap
  std::vector<float> gradient;     // |∇g| at the contour pixels (HU/mm)
  std::vector<float> deep;         // grey values more than two pixels inside the contour
};

// Signed distance of one slice to its sub-pixel iso-contour. Each contour pixel q (a pixel with
// a 4-neighbour across the level) gets its foot point f = q + s·ĝ on the contour, with s =
// (T − g)/|∇g| (clamped to a pixel) and ĝ = ∇g/|∇g|; a pixel p takes the nearest contour pixel
// q* (exact EDT with feature indices) and the distance to the tangent line of f(q*), blended
// into the distance to f(q*) itself where p lies off the normal (beyond a tip): the line is
// exact for straight contours, where the pixel distance |p − q*| + s was off by up to 0.07 mm at
// two pixels (measured on a tilted plane, ResampleSlices.ExactOnATiltedPlaneWithUnevenSteps).
SliceDistance slice_distance(const Volume& vol, int k, double T, double cap) {
  const Grid& g = vol.grid;
  const int nx = g.nx, ny = g.ny;
  const double sx = g.spacing_x_mm, sy = g.spacing_y_mm, h = std::min(sx, sy);
  const std::size_t n = static_cast<std::size_t>(nx) * ny;
  const float* s = vol.values.data() + g.index(0, 0, k);
  const auto in = [&](int i, int j) { return s[static_cast<std::size_t>(i + nx * j)] >= T; };
  std::vector<Eigen::Vector2d> foot(n), dir(n);  // foot point (mm) and unit ĝ of contour pixels
  std::vector<char> contour(n, 0);
  SliceDistance out;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const bool a = in(i, j);
      const bool c = (i > 0 && in(i - 1, j) != a) || (i + 1 < nx && in(i + 1, j) != a) ||
                     (j > 0 && in(i, j - 1) != a) || (j + 1 < ny && in(i, j + 1) != a);
      if (!c) continue;
      const std::size_t p = static_cast<std::size_t>(i + nx * j);
      const int i0 = std::max(i - 1, 0), i1 = std::min(i + 1, nx - 1), j0 = std::max(j - 1, 0), j1 = std::min(j + 1, ny - 1);
      const double gx = (s[i1 + nx * j] - s[i0 + nx * j]) / ((i1 - i0) * sx);
      const double gy = (s[i + nx * j1] - s[i + nx * j0]) / ((j1 - j0) * sy);
      const double grad = std::hypot(gx, gy);
      double sd = grad > 0.0 ? (T - s[p]) / grad : (a ? -0.5 * h : 0.5 * h);
      sd = a ? std::clamp(sd, -h, 0.0) : std::clamp(sd, 0.0, h);
      const Eigen::Vector2d u = grad > 0.0 ? Eigen::Vector2d(gx / grad, gy / grad) : Eigen::Vector2d::Zero();
      foot[p] = Eigen::Vector2d(i * sx, j * sy) + sd * u;
      dir[p] = u;
      contour[p] = 1;
      out.gradient.push_back(static_cast<float>(grad));
    }
  out.d.assign(n, 0.0f);
  if (out.gradient.empty()) {
    for (std::size_t p = 0; p < n; ++p) out.d[p] = static_cast<float>(s[p] >= T ? -cap : cap);
    return out;
  }
  // Two passes (rows, then columns) carrying the nearest contour pixel.
  std::vector<double> row_d(n);
  std::vector<int> row_arg(n);
  {
    std::vector<double> f(static_cast<std::size_t>(nx)), d(static_cast<std::size_t>(nx)), z(static_cast<std::size_t>(nx) + 1);
    std::vector<int> feat(static_cast<std::size_t>(nx)), arg(static_cast<std::size_t>(nx)), v(static_cast<std::size_t>(nx));
    for (int j = 0; j < ny; ++j) {
      for (int i = 0; i < nx; ++i) {
        const std::size_t p = static_cast<std::size_t>(i + nx * j);
        f[static_cast<std::size_t>(i)] = contour[p] ? 0.0 : kInf;
        feat[static_cast<std::size_t>(i)] = static_cast<int>(p);
      }
      edt_1d(f, feat, d, arg, sx, v, z);
      for (int i = 0; i < nx; ++i) {
        row_d[static_cast<std::size_t>(i + nx * j)] = d[static_cast<std::size_t>(i)];
        row_arg[static_cast<std::size_t>(i + nx * j)] = arg[static_cast<std::size_t>(i)];
      }
    }
  }
  {
    std::vector<double> f(static_cast<std::size_t>(ny)), d(static_cast<std::size_t>(ny)), z(static_cast<std::size_t>(ny) + 1);
    std::vector<int> feat(static_cast<std::size_t>(ny)), arg(static_cast<std::size_t>(ny)), v(static_cast<std::size_t>(ny));
    for (int i = 0; i < nx; ++i) {
      for (int j = 0; j < ny; ++j) {
        f[static_cast<std::size_t>(j)] = row_d[static_cast<std::size_t>(i + nx * j)];
        feat[static_cast<std::size_t>(j)] = row_arg[static_cast<std::size_t>(i + nx * j)];
      }
      edt_1d(f, feat, d, arg, sy, v, z);
      for (int j = 0; j < ny; ++j) {
        const std::size_t p = static_cast<std::size_t>(i + nx * j);
        const int q = arg[static_cast<std::size_t>(j)];
        const double side = s[p] >= T ? -1.0 : 1.0;
        const Eigen::Vector2d r = Eigen::Vector2d(i * sx, j * sy) - foot[static_cast<std::size_t>(q)];
        const double point = r.norm();
        const double line = -side * r.dot(dir[static_cast<std::size_t>(q)]);  // along the outward normal
        const double cosine = point > 0.0 ? line / point : 1.0;
        const double w = std::clamp((cosine - 0.3) / 0.3, 0.0, 1.0);
        const double dist = w * std::max(line, 0.0) + (1.0 - w) * point;
        out.d[p] = static_cast<float>(std::clamp(side * dist, -cap, cap));
        if (side < 0 && dist > 2.0 * h) out.deep.push_back(s[p]);
      }
    }
  }
  return out;
}

}  // namespace

void ResampleParams::validate() const {
  if (!std::isfinite(threshold)) throw InvalidParameter("ResampleParams::threshold: must be finite");
  if (!(min_step_px > 1.0 && std::isfinite(min_step_px)))
    throw InvalidParameter("ResampleParams::min_step_px = " + std::to_string(min_step_px) + ": must be > 1");
  if (!(max_step_px > 0.0 && std::isfinite(max_step_px)))
    throw InvalidParameter("ResampleParams::max_step_px = " + std::to_string(max_step_px) + ": must be > 0");
  if (!(ramp_steps > 0.0 && std::isfinite(ramp_steps)))
    throw InvalidParameter("ResampleParams::ramp_steps = " + std::to_string(ramp_steps) + ": must be > 0");
}

bool needs_resampling(const Grid& grid, const ResampleParams& params) {
  if (grid.nz < 2) return false;
  const double pixel = std::min(grid.spacing_x_mm, grid.spacing_y_mm);
  return grid.mean_slice_step_mm() > params.min_step_px * pixel;
}

ResampleResult resample_slices(const Volume& volume, const ResampleParams& params) {
  params.validate();
  volume.validate();
  const auto t0 = std::chrono::steady_clock::now();
  ResampleResult r;
  const Grid& g = volume.grid;
  r.report.input_slices = g.nz;
  r.report.input_mean_step_mm = g.mean_slice_step_mm();
  if (!needs_resampling(g, params)) {
    r.volume = volume;
    r.report.output_slices = g.nz;
    r.report.output_max_step_mm = r.report.input_mean_step_mm;
    return r;
  }
  const double pixel = std::min(g.spacing_x_mm, g.spacing_y_mm);
  const double T = params.threshold;
  double max_step = 0.0;
  for (int k = 0; k + 1 < g.nz; ++k) max_step = std::max(max_step, g.slice_z_mm[k + 1] - g.slice_z_mm[k]);
  const double cap = 4.0 * max_step;

  std::vector<SliceDistance> dist(static_cast<std::size_t>(g.nz));
  tbb::parallel_for(tbb::blocked_range<int>(0, g.nz, 1), [&](const tbb::blocked_range<int>& rr) {
    for (int k = rr.begin(); k < rr.end(); ++k) dist[static_cast<std::size_t>(k)] = slice_distance(volume, k, T, cap);
  });
  std::vector<float> grads, deep;
  for (auto& sd : dist) {
    grads.insert(grads.end(), sd.gradient.begin(), sd.gradient.end());
    deep.insert(deep.end(), sd.deep.begin(), sd.deep.end());
    std::vector<float>().swap(sd.gradient);
    std::vector<float>().swap(sd.deep);
  }
  double bone_level = std::numeric_limits<double>::quiet_NaN();
  if (!deep.empty()) {
    const std::size_t mid = deep.size() / 2;
    std::nth_element(deep.begin(), deep.begin() + static_cast<std::ptrdiff_t>(mid), deep.end());
    bone_level = deep[mid];
  }
  r.report.bone_level = bone_level;
  r.report.contour_pixels = grads.size();
  double c = 0.0;
  if (!grads.empty()) {
    const std::size_t mid = grads.size() / 2;
    std::nth_element(grads.begin(), grads.begin() + static_cast<std::ptrdiff_t>(mid), grads.end());
    c = grads[mid];
  }
  if (!(c > 0.0)) c = 1.0;  // no contour, or a flat one: any positive slope encodes D
  r.report.contrast_hu_per_mm = c;

  // Output slices: n_k sub-steps in gap k.
  struct Out {
    int k;
    double t;
  };
  std::vector<Out> outs;
  std::vector<double> z_out;
  double out_max = 0.0;
  for (int k = 0; k + 1 < g.nz; ++k) {
    const double step = g.slice_z_mm[k + 1] - g.slice_z_mm[k];
    const int n = std::max(1, static_cast<int>(std::ceil(step / (params.max_step_px * pixel) - 1e-9)));
    out_max = std::max(out_max, step / n);
    for (int s = 0; s < n; ++s) {
      outs.push_back({k, static_cast<double>(s) / n});
      z_out.push_back(g.slice_z_mm[k] + step * s / n);
    }
  }
  outs.push_back({g.nz - 1, 0.0});
  z_out.push_back(g.slice_z_mm.back());
  const double ramp = params.ramp_steps * std::max(out_max, pixel);

  Grid og = g;
  og.nz = static_cast<int>(z_out.size());
  og.slice_z_mm = z_out;
  r.volume.grid = og;
  r.volume.unit = volume.unit;
  r.volume.source = volume.source;
  r.volume.values.assign(og.voxel_count(), 0.0f);
  const std::size_t plane = static_cast<std::size_t>(g.nx) * g.ny;
  const auto step_of = [&](int k) { return g.slice_z_mm[k + 1] - g.slice_z_mm[k]; };
  // Centred derivative of D along z at slice k (Bessel / three-point, non-uniform steps).
  const auto slope = [&](int k, std::size_t p) {
    const auto D = [&](int kk) { return static_cast<double>(dist[static_cast<std::size_t>(kk)].d[p]); };
    if (k == 0) return (D(1) - D(0)) / step_of(0);
    if (k == g.nz - 1) return (D(k) - D(k - 1)) / step_of(k - 1);
    const double hl = step_of(k - 1), hr = step_of(k);
    return ((D(k + 1) - D(k)) / hr * hl + (D(k) - D(k - 1)) / hl * hr) / (hl + hr);
  };
  // Partial-volume heights (ResampleParams::partial_volume_heights): per gap k and column whose
  // grey value crosses the threshold between slices k and k+1, the edge height t_e (local t) of
  // the slice-profile model — box slabs of the step, bone and tissue levels from the window —
  // smoothed over the neighbouring crossing columns (normalised box average, r = 2 pixels), and
  // the shape-based zero t_s of the column's Hermite D. The column is then read through a
  // monotone warp φ of [0, 1] with φ(0) = 0, φ(1) = 1, φ(t_e) = t_s (two cubic Hermite pieces,
  // slope 1 at the slices where monotonicity allows: C¹ across them): its values at the slices
  // and its range stay, its zero moves to the model's height. Columns that do not cross keep D.
  const auto hermite = [&](int k, std::size_t p, double t) {
    const double h = step_of(k);
    const double h00 = 2 * t * t * t - 3 * t * t + 1, h10 = t * t * t - 2 * t * t + t, h01 = -2 * t * t * t + 3 * t * t,
                 h11 = t * t * t - t * t;
    return h00 * dist[static_cast<std::size_t>(k)].d[p] + h10 * h * slope(k, p) +
           h01 * dist[static_cast<std::size_t>(k + 1)].d[p] + h11 * h * slope(k + 1, p);
  };
  struct Warp {
    std::vector<float> te, ts;  // per column; te < 0: no warp
  };
  std::vector<Warp> warps(static_cast<std::size_t>(g.nz > 1 ? g.nz - 1 : 0));
  if (params.partial_volume_heights) {
    std::vector<std::size_t> pv_cols(warps.size(), 0), thin_cols(warps.size(), 0);
    tbb::parallel_for(tbb::blocked_range<int>(0, g.nz - 1, 1), [&](const tbb::blocked_range<int>& rr) {
      for (int k = rr.begin(); k < rr.end(); ++k) {
        std::vector<float> raw(plane, -1.0f), zero(plane, -1.0f);
        bool any = false;
        const auto val = [&](int kk, std::size_t p) {
          return static_cast<double>(volume.values[static_cast<std::size_t>(kk) * plane + p]);
        };
        for (std::size_t p = 0; p < plane; ++p) {
          const double g0 = val(k, p), g1 = val(k + 1, p);
          if ((g0 >= T) == (g1 >= T)) continue;
          const bool in_below = g0 >= T;
          const int a = in_below ? k : k + 1, b = in_below ? k + 1 : k, sdir = in_below ? 1 : -1;
          const int a2 = a - sdir, b2 = b + sdir;  // one slice farther on each side
          const bool have_a2 = a2 >= 0 && a2 < g.nz, have_b2 = b2 >= 0 && b2 < g.nz;
          const double ga = val(a, p), gb = val(b, p);
          const double ga2 = have_a2 ? val(a2, p) : ga, gb2 = have_b2 ? val(b2, p) : gb;
          const double vout = std::min(gb, gb2);
          double vin = std::max(ga, ga2);
          const double tol = 0.1 * std::abs(vin - vout);
          const bool one_edge = have_a2 && have_b2 && ga2 >= ga - tol && gb >= gb2 - tol;
          bool thin = false;
          if (!one_edge) {
            // Bone in one or two slices (a plate, a tube, a process's end): the window holds
            // no bone level; the volume's (median deep inside the contours) stands in.
            if (!std::isfinite(bone_level) || bone_level <= vin) continue;
            vin = bone_level;
            thin = true;
          }
          if (!(vin > T && vout < T)) continue;
          const auto frac = [&](double v) { return std::clamp((v - vout) / (vin - vout), 0.0, 1.0); };
          // Bone fills slabs a, b from slab a's inner boundary; the threshold's crossing of a
          // box-profiled edge lies (½ − τ)·Δz beyond the half level.
          const double tau = (T - vout) / (vin - vout);
          const double fill = frac(ga) + frac(gb) + (0.5 - tau);
          const double te = in_below ? fill - 0.5 : 1.0 - (fill - 0.5);  // in gap k's local t
          // Shape-based zero of the column (D changes sign between the slices): bisection.
          double lo = 0.0, hi = 1.0;
          const bool neg_lo = hermite(k, p, 0.0) < 0;
          for (int it = 0; it < 30; ++it) {
            const double mid = 0.5 * (lo + hi);
            ((hermite(k, p, mid) < 0) == neg_lo ? lo : hi) = mid;
          }
          // Walls (both contours within a pixel of the column: the surface steep) keep the
          // shape-based zero, whose in-plane contours are exact there, while the column's slab
          // fractions are mostly in-plane partial volume; the model's height takes over as the
          // nearer contour moves away (a shallow surface), fully from two pixels.
          const double near = std::min(std::abs(dist[static_cast<std::size_t>(k)].d[p]),
                                       std::abs(dist[static_cast<std::size_t>(k + 1)].d[p]));
          const double w_pv = std::clamp((near - pixel) / pixel, 0.0, 1.0);
          const double ts = 0.5 * (lo + hi);
          raw[p] = static_cast<float>(std::clamp(w_pv * te + (1.0 - w_pv) * ts, 0.02, 0.98));
          zero[p] = static_cast<float>(std::clamp(ts, 0.02, 0.98));
          any = true;
          ++pv_cols[static_cast<std::size_t>(k)];
          if (thin) ++thin_cols[static_cast<std::size_t>(k)];
        }
        if (!any) continue;
        const int R = 2, nx = g.nx, ny = g.ny;
        Warp& w = warps[static_cast<std::size_t>(k)];
        w.te.assign(plane, -1.0f);
        w.ts = zero;
        for (int j = 0; j < ny; ++j)
          for (int i = 0; i < nx; ++i) {
            const std::size_t p = static_cast<std::size_t>(i + nx * j);
            if (raw[p] < 0) continue;
            double sum = 0;
            int cnt = 0;
            for (int jj = std::max(0, j - R); jj <= std::min(ny - 1, j + R); ++jj)
              for (int ii = std::max(0, i - R); ii <= std::min(nx - 1, i + R); ++ii) {
                const float v = raw[static_cast<std::size_t>(ii + nx * jj)];
                if (v < 0) continue;
                sum += v;
                ++cnt;
              }
            w.te[p] = static_cast<float>(sum / cnt);
          }
      }
    });
    for (std::size_t k = 0; k < warps.size(); ++k) {
      r.report.partial_volume_columns += pv_cols[k];
      r.report.thin_columns += thin_cols[k];
    }
  }
  // φ(t) through (0, 0), (te, ts), (1, 1): cubic Hermite pieces, slope 1 at the ends where the
  // secant allows it (≤ 3 × secant: monotone, Fritsch & Carlson 1980), harmonic mean at te.
  const auto warp = [](double t, double te, double ts) {
    const double s1 = ts / te, s2 = (1 - ts) / (1 - te);
    const double m0 = std::min(1.0, 3 * s1), m1 = std::min(1.0, 3 * s2), m = 2 * s1 * s2 / (s1 + s2);
    const auto piece = [](double u, double y0, double y1, double d0, double d1, double len) {
      const double h00 = 2 * u * u * u - 3 * u * u + 1, h10 = u * u * u - 2 * u * u + u, h01 = -2 * u * u * u + 3 * u * u,
                   h11 = u * u * u - u * u;
      return h00 * y0 + h10 * len * d0 + h01 * y1 + h11 * len * d1;
    };
    if (t <= te) return piece(t / te, 0.0, ts, m0, m, te);
    return piece((t - te) / (1 - te), ts, 1.0, m, m1, 1 - te);
  };

  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, outs.size(), 1), [&](const tbb::blocked_range<std::size_t>& rr) {
    for (std::size_t o = rr.begin(); o < rr.end(); ++o) {
      const int k = outs[o].k;
      const double t = outs[o].t;
      float* dst = r.volume.values.data() + o * plane;
      const float* g0 = volume.values.data() + static_cast<std::size_t>(k) * plane;
      const bool last = k == g.nz - 1 || t == 0.0;
      const float* g1 = last ? g0 : g0 + plane;
      const double h = last ? 0.0 : step_of(k);
      const double h00 = 2 * t * t * t - 3 * t * t + 1, h10 = t * t * t - 2 * t * t + t, h01 = -2 * t * t * t + 3 * t * t,
                   h11 = t * t * t - t * t;
      for (std::size_t p = 0; p < plane; ++p) {
        double D, glin;
        if (last) {
          D = dist[static_cast<std::size_t>(k)].d[p];
          glin = g0[p];
        } else {
          const Warp& w = warps[static_cast<std::size_t>(k)];
          if (!w.te.empty() && w.te[p] >= 0) {
            D = hermite(k, p, warp(t, w.te[p], w.ts[p]));
          } else {
            D = h00 * dist[static_cast<std::size_t>(k)].d[p] + h10 * h * slope(k, p) +
                h01 * dist[static_cast<std::size_t>(k + 1)].d[p] + h11 * h * slope(k + 1, p);
          }
          glin = (1 - t) * g0[p] + t * g1[p];
        }
        double v;
        if (std::abs(D) <= ramp) {
          v = T - c * D;
        } else {
          const double side = D < 0 ? 1.0 : -1.0;  // +1: bone side
          v = (glin - T) * side >= c * ramp ? glin : T + side * c * ramp;
        }
        dst[p] = static_cast<float>(v);
      }
    }
  });
  r.report.resampled = true;
  r.report.output_slices = og.nz;
  r.report.output_max_step_mm = out_max;
  r.report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

nlohmann::json to_json(const ResampleReport& r) {
  return {{"resampled", r.resampled},
          {"input_slices", r.input_slices},
          {"output_slices", r.output_slices},
          {"input_mean_step_mm", r.input_mean_step_mm},
          {"output_max_step_mm", r.output_max_step_mm},
          {"contrast_hu_per_mm", r.contrast_hu_per_mm},
          {"contour_pixels", r.contour_pixels},
          {"bone_level", std::isfinite(r.bone_level) ? nlohmann::json(r.bone_level) : nlohmann::json(nullptr)},
          {"partial_volume_columns", r.partial_volume_columns},
          {"thin_columns", r.thin_columns},
          {"seconds", r.seconds}};
}

}  // namespace ctmesh::interp
