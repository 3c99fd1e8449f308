#include "segment/segment.h"

#include "core/errors.h"
#include "core/memory.h"
#include "core/timer.h"
#include "segment/components.h"

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>
#include <string>

namespace ctmesh::segment {
namespace {

[[noreturn]] void bad(const std::string& field, double value, const std::string& rule) {
  std::ostringstream os;
  os << "SegmentParams." << field << " = " << value << ": must be " << rule;
  throw InvalidParameter(os.str());
}

/// Thickness (mm) a slice stands for: half the distance to each neighbour (the one step of
/// an end slice counts twice), so per-slice volumes add up over uneven spacing.
std::vector<double> slice_thickness_mm(const Grid& g) {
  std::vector<double> t(static_cast<std::size_t>(g.nz), 1.0);
  if (g.nz == 1) {
    t[0] = std::sqrt(g.spacing_x_mm * g.spacing_y_mm);  // no slice step: assume a cubic-ish voxel
    return t;
  }
  for (int k = 0; k < g.nz; ++k) {
    const std::size_t kk = static_cast<std::size_t>(k);
    const double lo = k > 0 ? g.slice_z_mm[kk] - g.slice_z_mm[kk - 1] : g.slice_z_mm[1] - g.slice_z_mm[0];
    const double hi = k + 1 < g.nz ? g.slice_z_mm[kk + 1] - g.slice_z_mm[kk] : lo;
    t[kk] = 0.5 * (lo + hi);
  }
  return t;
}

/// Otsu's threshold of the samples in [lo, hi) (256 bins), the bin edge that maximises the
/// between-class variance.
double otsu_threshold(const std::vector<float>& values, double lo, double hi) {
  constexpr int kBins = 256;
  std::vector<double> hist(kBins, 0.0);
  const double w = (hi - lo) / kBins;
  double total = 0;
  for (float f : values) {
    if (f < lo || f >= hi) continue;
    int b = static_cast<int>((f - lo) / w);
    b = std::clamp(b, 0, kBins - 1);
    hist[static_cast<std::size_t>(b)] += 1;
    total += 1;
  }
  if (total == 0) return 0.5 * (lo + hi);
  double sum_all = 0;
  for (int b = 0; b < kBins; ++b) sum_all += b * hist[static_cast<std::size_t>(b)];
  double w0 = 0, sum0 = 0, best = -1;
  int best_b = kBins / 2;
  for (int b = 0; b < kBins - 1; ++b) {
    w0 += hist[static_cast<std::size_t>(b)];
    sum0 += b * hist[static_cast<std::size_t>(b)];
    const double w1 = total - w0;
    if (w0 == 0 || w1 == 0) continue;
    const double m0 = sum0 / w0, m1 = (sum_all - sum0) / w1;
    const double between = w0 * w1 * (m0 - m1) * (m0 - m1);
    if (between > best) {
      best = between;
      best_b = b;
    }
  }
  return lo + (best_b + 1) * w;  // upper edge of the last background bin
}

/// Nearest slice index of a grid-frame z, or -1 when z is more than half a step outside.
int nearest_slice(const Grid& g, double z) {
  const auto& s = g.slice_z_mm;
  const double half_first = g.nz > 1 ? 0.5 * (s[1] - s[0]) : 0.5 * std::sqrt(g.spacing_x_mm * g.spacing_y_mm);
  const double half_last = g.nz > 1 ? 0.5 * (s.back() - s[s.size() - 2]) : half_first;
  if (z < s.front() - half_first || z > s.back() + half_last) return -1;
  const auto it = std::lower_bound(s.begin(), s.end(), z);
  if (it == s.begin()) return 0;
  if (it == s.end()) return g.nz - 1;
  const int k = static_cast<int>(it - s.begin());
  return (z - s[static_cast<std::size_t>(k - 1)] < s[static_cast<std::size_t>(k)] - z) ? k - 1 : k;
}

/// Runs Chan–Vese on every slice (§3); fills `mask` (in: initial threshold mask, out: CV mask)
/// and `phi`. With a body mask, only initial pixels inside the body seed the contour (so a
/// couch or table neither widens the ROI nor drags c2 towards air).
void run_chan_vese(const Volume& vol, const SegmentParams& p, const Mask* body, Mask& mask, std::vector<float>& phi,
                   ChanVeseSummary& sum) {
  const Grid& g = vol.grid;
  const int nx = g.nx, ny = g.ny, nz = g.nz;
  const std::size_t plane = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  double lo = p.window_lo, hi = p.window_hi;
  if (std::isnan(lo)) {
    if (vol.unit == ValueUnit::hounsfield) {
      lo = -500.0;
      hi = 1500.0;
    } else {
      const auto mm = std::minmax_element(vol.values.begin(), vol.values.end());
      lo = *mm.first;
      hi = *mm.second > *mm.first ? *mm.second : *mm.first + 1.0;
    }
  }
  sum.run = true;
  sum.window_lo = lo;
  sum.window_hi = hi;
  const double scale = 255.0 / (hi - lo);
  check_allocation(saturating_mul(vol.values.size(), sizeof(float)), "segment: Chan-Vese level set");
  phi.assign(vol.values.size(), static_cast<float>(-p.init_clip_px));
  const int mx = static_cast<int>(std::ceil(p.roi_margin_mm / g.spacing_x_mm));
  const int my = static_cast<int>(std::ceil(p.roi_margin_mm / g.spacing_y_mm));
  const float clip = static_cast<float>(p.init_clip_px);
  const double pixel_mm = std::sqrt(g.spacing_x_mm * g.spacing_y_mm);  // band width in pixels
  ChanVeseParams cvp = p.chan_vese;
  if (p.mu_reference_pixel_mm > 0) cvp.mu *= p.mu_reference_pixel_mm / pixel_mm;
  sum.mu = cvp.mu;

  std::vector<ChanVeseSliceStats> stats(static_cast<std::size_t>(nz));
  std::vector<char> ran(static_cast<std::size_t>(nz), 0);
  std::vector<std::size_t> roi_px(static_cast<std::size_t>(nz), 0), removed(static_cast<std::size_t>(nz), 0);

  tbb::parallel_for(0, nz, [&](int k) {
    std::uint8_t* m = mask.labels.data() + plane * static_cast<std::size_t>(k);
    if (body) {
      const std::uint8_t* b = body->labels.data() + plane * static_cast<std::size_t>(k);
      for (std::size_t v = 0; v < plane; ++v) m[v] = m[v] && b[v];
    }
    int i0 = nx, i1 = -1, j0 = ny, j1 = -1;
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        if (m[i + static_cast<std::size_t>(nx) * j]) {
          i0 = std::min(i0, i);
          i1 = std::max(i1, i);
          j0 = std::min(j0, j);
          j1 = std::max(j1, j);
        }
    if (i1 < 0) return;  // no bone in this slice: nothing to initialise from (mask stays empty)
    i0 = std::max(0, i0 - mx);
    i1 = std::min(nx - 1, i1 + mx);
    j0 = std::max(0, j0 - my);
    j1 = std::min(ny - 1, j1 + my);
    const int w = i1 - i0 + 1, h = j1 - j0 + 1;
    cv::Mat inside(h, w, CV_8U), outside(h, w, CV_8U);
    std::vector<float> u(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
    const float* src = vol.values.data() + plane * static_cast<std::size_t>(k);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const std::size_t v = static_cast<std::size_t>(i0 + x) + static_cast<std::size_t>(nx) * (j0 + y);
        const bool in = m[v] != 0;
        inside.at<std::uint8_t>(y, x) = in ? 255 : 0;
        outside.at<std::uint8_t>(y, x) = in ? 0 : 255;
        u[static_cast<std::size_t>(x) + static_cast<std::size_t>(w) * y] =
            static_cast<float>(std::clamp((src[v] - lo) * scale, 0.0, 255.0));
      }
    // Pixel signed distance of the initial mask (positive inside), exact L2, clipped (§3.5).
    cv::Mat d_in, d_out;
    cv::distanceTransform(inside, d_in, cv::DIST_L2, cv::DIST_MASK_PRECISE);
    cv::distanceTransform(outside, d_out, cv::DIST_L2, cv::DIST_MASK_PRECISE);
    // Narrow band: pixels within roi_margin_mm of the initial mask are evolved and define
    // c1 / c2 (§3.4: c2 then describes the tissue next to the bone, not air or distant organs).
    std::vector<float> roi_phi(u.size());
    std::vector<unsigned char> band(u.size());
    std::size_t band_px = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const bool in = inside.at<std::uint8_t>(y, x) != 0;
        const float val = in ? d_in.at<float>(y, x) : -d_out.at<float>(y, x);
        const std::size_t r = static_cast<std::size_t>(x) + static_cast<std::size_t>(w) * y;
        roi_phi[r] = std::clamp(val, -clip, clip);
        band[r] = in || d_out.at<float>(y, x) * pixel_mm <= p.roi_margin_mm;
        band_px += band[r];
      }
    const std::size_t kk = static_cast<std::size_t>(k);
    stats[kk] = chan_vese_2d(u.data(), w, h, roi_phi.data(), cvp, band.data());
    ran[kk] = 1;
    roi_px[kk] = band_px;

    // Mask = φ >= 0, then 2-D components below min_slice_component_px removed (4-connected).
    cv::Mat cvm(h, w, CV_8U);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        cvm.at<std::uint8_t>(y, x) = roi_phi[static_cast<std::size_t>(x) + static_cast<std::size_t>(w) * y] >= 0.0f;
    cv::Mat lab, st, cen;
    const int ncomp = cv::connectedComponentsWithStats(cvm, lab, st, cen, 4, CV_32S);
    std::vector<char> small(static_cast<std::size_t>(ncomp), 0);
    for (int c = 1; c < ncomp; ++c)
      small[static_cast<std::size_t>(c)] = st.at<int>(c, cv::CC_STAT_AREA) < p.min_slice_component_px;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const std::size_t v = static_cast<std::size_t>(i0 + x) + static_cast<std::size_t>(nx) * (j0 + y);
        const std::size_t r = static_cast<std::size_t>(x) + static_cast<std::size_t>(w) * y;
        phi[plane * kk + v] = roi_phi[r];
        const int c = lab.at<int>(y, x);
        const bool keep = c > 0 && !small[static_cast<std::size_t>(c)];
        if (c > 0 && !keep) ++removed[kk];
        m[v] = keep ? 1 : 0;
      }
  });

  // Summary.
  std::size_t all_px = 0, roi_all = 0;
  double it_sum = 0, flip_sum = 0, c1s = 0, c2s = 0, secs = 0;
  for (int k = 0; k < nz; ++k) {
    const std::size_t kk = static_cast<std::size_t>(k);
    if (!ran[kk]) continue;
    const ChanVeseSliceStats& s = stats[kk];
    if (sum.slices_run == 0) {
      sum.iterations_min = sum.iterations_max = s.iterations;
    }
    ++sum.slices_run;
    sum.iterations_min = std::min(sum.iterations_min, s.iterations);
    sum.iterations_max = std::max(sum.iterations_max, s.iterations);
    it_sum += s.iterations;
    flip_sum += s.last_flip_sweep;
    sum.last_flip_sweep_max = std::max(sum.last_flip_sweep_max, s.last_flip_sweep);
    sum.rms_change_px_max = std::max(sum.rms_change_px_max, s.rms_change_px);
    sum.sign_changes += s.sign_changes;
    sum.small_components_removed_px += removed[kk];
    sum.slices_negated += s.negated ? 1 : 0;
    c1s += s.c1;
    c2s += s.c2;
    secs += s.seconds;
    sum.seconds_per_slice_max = std::max(sum.seconds_per_slice_max, s.seconds);
    all_px += plane;
    roi_all += roi_px[kk];
    sum.slice_index.push_back(k);
    sum.slices.push_back(s);
  }
  if (sum.slices_run > 0) {
    const double n = sum.slices_run;
    sum.iterations_mean = it_sum / n;
    sum.last_flip_sweep_mean = flip_sum / n;
    sum.c1_mean = c1s / n;
    sum.c2_mean = c2s / n;
    sum.seconds_per_slice_mean = secs / n;
    sum.roi_fraction = static_cast<double>(roi_all) / static_cast<double>(all_px);
  }
}

/// Number of v in [0, n) with pred(v), over both cores (pred may write per-voxel results).
template <class Pred>
std::size_t parallel_count(std::size_t n, Pred pred) {
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, n, std::size_t{1} << 16), std::size_t{0},
      [&](const tbb::blocked_range<std::size_t>& r, std::size_t acc) {
        for (std::size_t v = r.begin(); v != r.end(); ++v) acc += pred(v) ? 1 : 0;
        return acc;
      },
      [](std::size_t a, std::size_t b) { return a + b; });
}

}  // namespace

void SegmentParams::validate() const {
  if (!std::isfinite(threshold)) bad("threshold", threshold, "finite");
  if (!(std::isfinite(min_component_mm3) && min_component_mm3 >= 0))
    bad("min_component_mm3", min_component_mm3, "finite and >= 0");
  if (!(min_component_fraction >= 0 && min_component_fraction < 1))
    bad("min_component_fraction", min_component_fraction, "in [0, 1)");
  if (selection == Selection::at_point && !seed_point_lps_mm.allFinite())
    throw InvalidParameter("SegmentParams.seed_point_lps_mm: must be finite for selection at_point");
  if (!(std::isfinite(seed_search_mm) && seed_search_mm >= 0)) bad("seed_search_mm", seed_search_mm, "finite and >= 0");
  if (!std::isnan(body_threshold) && !(std::isfinite(body_threshold) && body_threshold < threshold))
    bad("body_threshold", body_threshold, "NaN (automatic) or finite and below threshold");
  if (!(std::isfinite(body_opening_mm) && body_opening_mm >= 0)) bad("body_opening_mm", body_opening_mm, "finite and >= 0");
  if (!(body_min_part_mm2 >= 0)) bad("body_min_part_mm2", body_min_part_mm2, ">= 0 (infinity allowed)");
  if (!(min_body_coverage >= 0 && min_body_coverage <= 1)) bad("min_body_coverage", min_body_coverage, "in [0, 1]");
  if (!(max_outside_body_fraction >= 0 && max_outside_body_fraction <= 1))
    bad("max_outside_body_fraction", max_outside_body_fraction, "in [0, 1]");
  chan_vese.validate();
  if (std::isnan(window_lo) != std::isnan(window_hi))
    throw InvalidParameter("SegmentParams.window_lo/window_hi: give both or neither (NaN = automatic)");
  if (!std::isnan(window_lo) && !(std::isfinite(window_lo) && std::isfinite(window_hi) && window_lo < window_hi)) {
    std::ostringstream os;
    os << "SegmentParams.window_lo/window_hi = [" << window_lo << ", " << window_hi << "]: must be finite with lo < hi";
    throw InvalidParameter(os.str());
  }
  if (!(std::isfinite(roi_margin_mm) && roi_margin_mm >= 0)) bad("roi_margin_mm", roi_margin_mm, "finite and >= 0");
  if (!(std::isfinite(init_clip_px) && init_clip_px > 0)) bad("init_clip_px", init_clip_px, "finite and > 0");
  if (!(std::isfinite(mu_reference_pixel_mm) && mu_reference_pixel_mm >= 0))
    bad("mu_reference_pixel_mm", mu_reference_pixel_mm, "finite and >= 0");
  if (min_slice_component_px < 0) bad("min_slice_component_px", min_slice_component_px, ">= 0");
}

Mask body_mask(const Volume& vol, const BodyMaskParams& p, BodyMaskStats* stats) {
  vol.validate();
  const Grid& g = vol.grid;
  BodyMaskStats st;
  st.computed = true;
  if (!std::isnan(p.threshold)) {
    st.threshold = p.threshold;
    st.threshold_source = "parameter";
  } else if (vol.unit == ValueUnit::hounsfield) {
    st.threshold = -300.0;  // between air/lung (< -500 HU) and fat (about -100 HU)
    st.threshold_source = "default -300 HU";
  } else {
    const auto mm = std::minmax_element(vol.values.begin(), vol.values.end());
    const double lo = *mm.first;
    const double hi = std::max(lo + 1e-3, std::min<double>(p.bone_threshold, *mm.second));
    st.threshold = otsu_threshold(vol.values, lo, hi);
    st.threshold_source = "otsu below bone threshold";
  }
  Mask out;
  out.grid = g;
  out.labels.assign(g.voxel_count(), 0);
  const int nx = g.nx, ny = g.ny;
  const std::size_t plane = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  const int rx = static_cast<int>(std::lround(p.opening_mm / g.spacing_x_mm));
  const int ry = static_cast<int>(std::lround(p.opening_mm / g.spacing_y_mm));
  const cv::Mat kernel = (rx > 0 || ry > 0)
                             ? cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * rx + 1, 2 * ry + 1))
                             : cv::Mat();
  const float thr = static_cast<float>(st.threshold);
  const float bone = static_cast<float>(p.bone_threshold);
  const double pixel_mm2 = g.spacing_x_mm * g.spacing_y_mm;
  std::vector<std::size_t> counts(static_cast<std::size_t>(g.nz), 0), extra(static_cast<std::size_t>(g.nz), 0);
  std::vector<std::size_t> above_all(static_cast<std::size_t>(g.nz), 0), above_inside(static_cast<std::size_t>(g.nz), 0);
  try {
    tbb::parallel_for(0, g.nz, [&](int k) {
      const std::size_t off = plane * static_cast<std::size_t>(k);
      cv::Mat bin(ny, nx, CV_8U);
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i)
          bin.at<std::uint8_t>(j, i) = vol.values[off + static_cast<std::size_t>(i) + static_cast<std::size_t>(nx) * j] > thr ? 255 : 0;
      if (!kernel.empty()) cv::morphologyEx(bin, bin, cv::MORPH_OPEN, kernel);
      cv::Mat lab, cst, cen;
      const int n = cv::connectedComponentsWithStats(bin, lab, cst, cen, 8, CV_32S);
      int best = 0, best_area = 0;
      for (int c = 1; c < n; ++c)
        if (cst.at<int>(c, cv::CC_STAT_AREA) > best_area) {
          best_area = cst.at<int>(c, cv::CC_STAT_AREA);
          best = c;
        }
      if (best == 0) return;
      // Body parts: the largest component, plus large components that are mostly soft tissue.
      std::vector<char> part(static_cast<std::size_t>(n), 0);
      part[static_cast<std::size_t>(best)] = 1;
      std::vector<std::size_t> tissue(static_cast<std::size_t>(n), 0);
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          const int c = lab.at<int>(j, i);
          if (c > 0 && vol.values[off + static_cast<std::size_t>(i) + static_cast<std::size_t>(nx) * j] <= bone)
            ++tissue[static_cast<std::size_t>(c)];
        }
      std::size_t parts = 0;
      for (int c = 1; c < n; ++c) {
        const double area = cst.at<int>(c, cv::CC_STAT_AREA);
        if (c == best || area * pixel_mm2 < p.min_part_mm2) continue;
        if (2 * tissue[static_cast<std::size_t>(c)] >= static_cast<std::size_t>(area)) {
          part[static_cast<std::size_t>(c)] = 1;
          ++parts;
        }
      }
      extra[static_cast<std::size_t>(k)] = parts;
      // Holes: 4-connected background components not touching the image border.
      cv::Mat bg(ny, nx, CV_8U);
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) bg.at<std::uint8_t>(j, i) = part[static_cast<std::size_t>(lab.at<int>(j, i))] ? 0 : 255;
      cv::Mat blab;
      const int nb = cv::connectedComponents(bg, blab, 4, CV_32S);
      std::vector<char> open(static_cast<std::size_t>(nb), 0);
      for (int i = 0; i < nx; ++i) {
        open[static_cast<std::size_t>(blab.at<int>(0, i))] = 1;
        open[static_cast<std::size_t>(blab.at<int>(ny - 1, i))] = 1;
      }
      for (int j = 0; j < ny; ++j) {
        open[static_cast<std::size_t>(blab.at<int>(j, 0))] = 1;
        open[static_cast<std::size_t>(blab.at<int>(j, nx - 1))] = 1;
      }
      std::size_t cnt = 0, above = 0, above_in = 0;
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) {
          const int b = blab.at<int>(j, i);
          const bool is_above = vol.values[off + static_cast<std::size_t>(i) + static_cast<std::size_t>(nx) * j] > thr;
          above += is_above;
          above_in += is_above && (b == 0 || !open[static_cast<std::size_t>(b)]);
          const bool body = b == 0 || !open[static_cast<std::size_t>(b)];  // label 0 = the body itself
          if (body) {
            out.labels[off + static_cast<std::size_t>(i) + static_cast<std::size_t>(nx) * j] = 1;
            ++cnt;
          }
        }
      counts[static_cast<std::size_t>(k)] = cnt;
      above_all[static_cast<std::size_t>(k)] = above;
      above_inside[static_cast<std::size_t>(k)] = above_in;
    });
  } catch (const cv::Exception& e) {
    throw ExternalToolError(std::string("body_mask: OpenCV failed: ") + e.what());
  }
  const std::vector<double> thick = slice_thickness_mm(g);
  std::size_t above_sum = 0, above_in_sum = 0;
  for (int k = 0; k < g.nz; ++k) {
    above_sum += above_all[static_cast<std::size_t>(k)];
    above_in_sum += above_inside[static_cast<std::size_t>(k)];
    const std::size_t c = counts[static_cast<std::size_t>(k)];
    st.voxels += c;
    st.extra_parts += extra[static_cast<std::size_t>(k)];
    st.volume_mm3 += static_cast<double>(c) * g.spacing_x_mm * g.spacing_y_mm * thick[static_cast<std::size_t>(k)];
    if (c == 0) ++st.empty_slices;
  }
  st.coverage = above_sum ? static_cast<double>(above_in_sum) / static_cast<double>(above_sum) : 0.0;
  if (stats) *stats = st;
  return out;
}

SegmentResult segment(const Volume& vol, const SegmentParams& p) {
  p.validate();
  vol.validate();
  Stopwatch clock;
  const Grid& g = vol.grid;
  const std::size_t n = g.voxel_count();
  check_allocation(saturating_mul(n, sizeof(std::int32_t) * 2 + 2), "segment: masks and component labels");
  SegmentResult res;
  SegmentReport& rep = res.report;
  rep.method = p.method;
  rep.selection = p.selection;
  rep.threshold = p.threshold;

  Mask mask;
  mask.grid = g;
  mask.labels.resize(n);
  const float thr = static_cast<float>(p.threshold);
  rep.voxels_above_threshold = parallel_count(n, [&](std::size_t v) {
    mask.labels[v] = vol.values[v] > thr ? 1 : 0;
    return mask.labels[v] != 0;
  });

  Mask body;
  if (p.selection == Selection::body) {
    BodyMaskParams bp;
    bp.threshold = p.body_threshold;
    bp.bone_threshold = p.threshold;
    bp.opening_mm = p.body_opening_mm;
    bp.min_part_mm2 = p.body_min_part_mm2;
    body = body_mask(vol, bp, &rep.body);
  }
  Selection selection = p.selection;
  if (selection == Selection::body) {
    const std::size_t in = parallel_count(n, [&](std::size_t v) { return mask.labels[v] && body.labels[v]; });
    rep.body.bone_inside_fraction =
        rep.voxels_above_threshold ? static_cast<double>(in) / static_cast<double>(rep.voxels_above_threshold) : 1.0;
    rep.body.used = rep.body.coverage >= p.min_body_coverage;
    if (!rep.body.used) {
      std::ostringstream os;
      os << "body outline not found: the body mask holds only " << 100.0 * rep.body.coverage
         << " % of the voxels above the body threshold " << rep.body.threshold
         << " (no visible skin/fat outline?); components were selected by volume only (min_volume)";
      rep.warnings.push_back(os.str());
      selection = Selection::min_volume;
    }
  }
  if (p.method == Method::chan_vese) {
    try {
      run_chan_vese(vol, p, rep.body.used ? &body : nullptr, mask, res.level_set, rep.chan_vese);
    } catch (const cv::Exception& e) {
      throw ExternalToolError(std::string("segment: OpenCV failed in Chan-Vese: ") + e.what());
    }
  }
  rep.voxels_before_selection = parallel_count(n, [&](std::size_t v) { return mask.labels[v] != 0; });

  // 3-D components and their statistics. They lie in the foreground's box (comps.box): the
  // per-voxel passes below visit only it.
  const Components comps = label_components(mask, Connectivity::six);
  const VoxelBox& fg = comps.box;
  const std::size_t nc = comps.count();
  rep.components_found = nc;
  const std::vector<double> thick = slice_thickness_mm(g);
  const double pixel_mm2 = g.spacing_x_mm * g.spacing_y_mm;
  std::vector<ComponentInfo> info(nc);
  std::vector<Eigen::Vector3d> centroid(nc, Eigen::Vector3d::Zero());
  std::vector<std::size_t> outside(nc, 0);
  for (int k = fg.lo[2]; k <= fg.hi[2]; ++k)
    for (int j = fg.lo[1]; j <= fg.hi[1]; ++j)
      for (int i = fg.lo[0]; i <= fg.hi[0]; ++i) {
        const std::int32_t c = comps.at(i, j, k);
        if (c == 0) continue;
        const std::size_t ci = static_cast<std::size_t>(c - 1);
        info[ci].volume_mm3 += pixel_mm2 * thick[static_cast<std::size_t>(k)];
        centroid[ci] += g.grid_mm(i, j, k);
        if (!body.labels.empty() && body.labels[g.index(i, j, k)] == 0) ++outside[ci];
      }
  for (std::size_t c = 0; c < nc; ++c) {
    info[c].voxels = comps.sizes[c];
    info[c].centroid_lps_mm = g.to_lps(centroid[c] / static_cast<double>(comps.sizes[c]));
    if (!body.labels.empty())
      info[c].outside_body_fraction = static_cast<double>(outside[c]) / static_cast<double>(comps.sizes[c]);
  }

  // Selection.
  switch (selection) {
    case Selection::body:
      for (auto& ci : info) {
        if (ci.outside_body_fraction > p.max_outside_body_fraction) ci.fate = ComponentFate::outside_body;
        else if (ci.volume_mm3 < p.min_component_mm3) ci.fate = ComponentFate::too_small;
      }
      break;
    case Selection::min_volume:
      for (auto& ci : info)
        if (ci.volume_mm3 < p.min_component_mm3) ci.fate = ComponentFate::too_small;
      break;
    case Selection::largest: {
      std::size_t best = 0;
      for (std::size_t c = 1; c < nc; ++c)
        if (info[c].voxels > info[best].voxels) best = c;
      for (std::size_t c = 0; c < nc; ++c)
        if (c != best) info[c].fate = ComponentFate::not_selected;
      break;
    }
    case Selection::at_point: {
      const Eigen::Vector3d gp = g.to_grid(p.seed_point_lps_mm);
      const int i = static_cast<int>(std::lround(gp.x() / g.spacing_x_mm));
      const int j = static_cast<int>(std::lround(gp.y() / g.spacing_y_mm));
      const int k = nearest_slice(g, gp.z());
      std::ostringstream where;
      where << "SegmentParams.seed_point_lps_mm (" << p.seed_point_lps_mm.x() << ", " << p.seed_point_lps_mm.y()
            << ", " << p.seed_point_lps_mm.z() << ")";
      if (i < 0 || j < 0 || k < 0 || i >= g.nx || j >= g.ny)
        throw InvalidParameter(where.str() + ": outside the volume");
      std::int32_t chosen = comps.at(i, j, k);
      if (chosen == 0) {
        // Nearest bone voxel within seed_search_mm (brute force over a small box).
        const int ri = static_cast<int>(std::ceil(p.seed_search_mm / g.spacing_x_mm));
        const int rj = static_cast<int>(std::ceil(p.seed_search_mm / g.spacing_y_mm));
        double best = p.seed_search_mm * p.seed_search_mm;
        for (int kk = 0; kk < g.nz; ++kk) {
          const double dz = g.slice_z_mm[static_cast<std::size_t>(kk)] - gp.z();
          if (dz * dz > best) continue;
          for (int jj = std::max(0, j - rj); jj <= std::min(g.ny - 1, j + rj); ++jj)
            for (int ii = std::max(0, i - ri); ii <= std::min(g.nx - 1, i + ri); ++ii) {
              const std::int32_t c = comps.at(ii, jj, kk);
              if (c == 0) continue;
              const double d2 = (g.grid_mm(ii, jj, kk) - gp).squaredNorm();
              if (d2 <= best) {
                best = d2;
                chosen = c;
              }
            }
        }
      }
      if (chosen == 0) {
        std::ostringstream os;
        os << where.str() << ": no bone voxel (value > " << p.threshold << ") within seed_search_mm = "
           << p.seed_search_mm << " mm";
        throw InvalidParameter(os.str());
      }
      for (std::size_t c = 0; c < nc; ++c)
        if (static_cast<std::int32_t>(c + 1) != chosen) info[c].fate = ComponentFate::not_selected;
      break;
    }
  }
  if (selection == Selection::body || selection == Selection::min_volume) {
    double largest = 0;
    for (const auto& ci : info)
      if (ci.fate == ComponentFate::kept) largest = std::max(largest, ci.volume_mm3);
    for (auto& ci : info)
      if (ci.fate == ComponentFate::kept && ci.volume_mm3 < p.min_component_fraction * largest)
        ci.fate = ComponentFate::too_small;
  }

  res.mask.grid = g;
  res.mask.labels.assign(n, 0);
  for (int k = fg.lo[2]; k <= fg.hi[2]; ++k)
    for (int j = fg.lo[1]; j <= fg.hi[1]; ++j)
      for (int i = fg.lo[0]; i <= fg.hi[0]; ++i) {
        const std::int32_t c = comps.at(i, j, k);
        if (c > 0 && info[static_cast<std::size_t>(c - 1)].fate == ComponentFate::kept) res.mask.labels[g.index(i, j, k)] = 1;
      }
  for (const auto& ci : info) {
    switch (ci.fate) {
      case ComponentFate::kept: ++rep.components_kept; break;
      case ComponentFate::outside_body: ++rep.dropped_outside_body; rep.dropped_outside_body_mm3 += ci.volume_mm3; break;
      case ComponentFate::too_small: ++rep.dropped_too_small; rep.dropped_too_small_mm3 += ci.volume_mm3; break;
      case ComponentFate::not_selected: ++rep.dropped_not_selected; rep.dropped_not_selected_mm3 += ci.volume_mm3; break;
    }
  }
  if (p.fill_cavities) rep.cavity_voxels_filled = fill_cavities(res.mask);
  if (!res.level_set.empty()) {
    // Keep "φ >= 0 exactly on the final mask": voxels that the selection dropped or the cavity
    // filling added change side with a magnitude of one pixel, so contour extraction on φ
    // sees no dropped components and no cavity walls.
    for (std::size_t v = 0; v < n; ++v) {
      const bool in = res.mask.labels[v] != 0;
      float& f = res.level_set[v];
      if (in && f < 0.0f) f = 1.0f;
      else if (!in && f >= 0.0f) f = -1.0f;
    }
  }

  // The kept voxels lie in `fg`, the cavities filled lie between them.
  for (int k = fg.lo[2]; k <= fg.hi[2]; ++k) {
    std::size_t cnt = 0;
    for (int j = fg.lo[1]; j <= fg.hi[1]; ++j)
      for (int i = fg.lo[0]; i <= fg.hi[0]; ++i) cnt += res.mask.labels[g.index(i, j, k)];
    rep.voxels += cnt;
    rep.volume_mm3 += static_cast<double>(cnt) * pixel_mm2 * thick[static_cast<std::size_t>(k)];
  }
  std::stable_sort(info.begin(), info.end(),
                   [](const ComponentInfo& a, const ComponentInfo& b) { return a.voxels > b.voxels; });
  rep.components = std::move(info);
  if (rep.voxels == 0) rep.warnings.push_back("the bone mask is empty after selection");
  if (p.selection == Selection::body && rep.body.voxels == 0)
    rep.warnings.push_back("the body mask is empty: every component counts as outside the body");
  if (vol.unit == ValueUnit::raw && p.threshold == 200.0)
    rep.warnings.push_back("threshold 200 is the HU default but the volume is not in HU; set a threshold in its units");
  rep.seconds = clock.seconds();
  return res;
}

const char* to_string(Method m) {
  switch (m) {
    case Method::threshold: return "threshold";
    case Method::chan_vese: return "chan_vese";
  }
  return "?";
}

const char* to_string(Selection s) {
  switch (s) {
    case Selection::body: return "body";
    case Selection::largest: return "largest";
    case Selection::min_volume: return "min_volume";
    case Selection::at_point: return "at_point";
  }
  return "?";
}

const char* to_string(ComponentFate f) {
  switch (f) {
    case ComponentFate::kept: return "kept";
    case ComponentFate::outside_body: return "outside_body";
    case ComponentFate::too_small: return "too_small";
    case ComponentFate::not_selected: return "not_selected";
  }
  return "?";
}

nlohmann::json to_json(const SegmentReport& r) {
  using nlohmann::json;
  json comps = json::array();
  for (std::size_t c = 0; c < r.components.size() && c < 50; ++c) {
    const ComponentInfo& ci = r.components[c];
    comps.push_back({{"voxels", ci.voxels},
                     {"volume_mm3", ci.volume_mm3},
                     {"outside_body_fraction", ci.outside_body_fraction},
                     {"centroid_lps_mm", {ci.centroid_lps_mm.x(), ci.centroid_lps_mm.y(), ci.centroid_lps_mm.z()}},
                     {"fate", to_string(ci.fate)}});
  }
  json j = {{"method", to_string(r.method)},
            {"selection", to_string(r.selection)},
            {"threshold", r.threshold},
            {"voxels_above_threshold", r.voxels_above_threshold},
            {"voxels_before_selection", r.voxels_before_selection},
            {"voxels", r.voxels},
            {"volume_mm3", r.volume_mm3},
            {"components_found", r.components_found},
            {"components_kept", r.components_kept},
            {"dropped_outside_body", r.dropped_outside_body},
            {"dropped_too_small", r.dropped_too_small},
            {"dropped_not_selected", r.dropped_not_selected},
            {"dropped_outside_body_mm3", r.dropped_outside_body_mm3},
            {"dropped_too_small_mm3", r.dropped_too_small_mm3},
            {"dropped_not_selected_mm3", r.dropped_not_selected_mm3},
            {"components", comps},
            {"components_listed", comps.size()},
            {"cavity_voxels_filled", r.cavity_voxels_filled},
            {"seconds", r.seconds},
            {"warnings", r.warnings}};
  j["body"] = {{"computed", r.body.computed},
               {"threshold", r.body.threshold},
               {"threshold_source", r.body.threshold_source},
               {"voxels", r.body.voxels},
               {"volume_mm3", r.body.volume_mm3},
               {"empty_slices", r.body.empty_slices},
               {"extra_parts", r.body.extra_parts},
               {"bone_inside_fraction", r.body.bone_inside_fraction},
               {"coverage", r.body.coverage},
               {"used", r.body.used}};
  const ChanVeseSummary& cv = r.chan_vese;
  json cvj = {{"run", cv.run}};
  if (cv.run) {
    json slices = json::array();
    for (std::size_t s = 0; s < cv.slices.size(); ++s) {
      const ChanVeseSliceStats& st = cv.slices[s];
      slices.push_back({{"k", cv.slice_index[s]},
                        {"iterations", st.iterations},
                        {"last_flip_sweep", st.last_flip_sweep},
                        {"rms_change_px", st.rms_change_px},
                        {"sign_changes", st.sign_changes},
                        {"c1", st.c1},
                        {"c2", st.c2},
                        {"negated", st.negated},
                        {"seconds", st.seconds}});
    }
    cvj.update({{"window_lo", cv.window_lo},
                {"window_hi", cv.window_hi},
                {"mu", cv.mu},
                {"slices_run", cv.slices_run},
                {"iterations_min", cv.iterations_min},
                {"iterations_mean", cv.iterations_mean},
                {"iterations_max", cv.iterations_max},
                {"last_flip_sweep_mean", cv.last_flip_sweep_mean},
                {"last_flip_sweep_max", cv.last_flip_sweep_max},
                {"rms_change_px_max", cv.rms_change_px_max},
                {"sign_changes", cv.sign_changes},
                {"small_components_removed_px", cv.small_components_removed_px},
                {"slices_negated", cv.slices_negated},
                {"c1_mean_8bit", cv.c1_mean},
                {"c2_mean_8bit", cv.c2_mean},
                {"seconds_per_slice_mean", cv.seconds_per_slice_mean},
                {"seconds_per_slice_max", cv.seconds_per_slice_max},
                {"roi_fraction", cv.roi_fraction},
                {"slices", slices}});
  }
  j["chan_vese"] = cvj;
  return j;
}

}  // namespace ctmesh::segment
