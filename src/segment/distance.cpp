#include "segment/distance.h"

#include "core/errors.h"
#include "core/memory.h"
#include "segment/components.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace ctmesh::segment {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

void check_mask(const Mask& mask, const char* fn) {
  mask.grid.validate(std::string(fn) + ": mask grid");
  if (mask.labels.size() != mask.grid.voxel_count())
    throw InvalidInput(std::string(fn) + ": mask has " + std::to_string(mask.labels.size()) +
                       " labels but its grid has " + std::to_string(mask.grid.voxel_count()) + " voxels");
}

/// Scratch of one 1-D transform (reused along a block of lines).
struct Line {
  std::vector<double> f, d;  // input / output squared distances
  std::vector<int> v;        // indices of the parabolas of the lower envelope
  std::vector<double> z;     // boundaries between envelope parabolas
  explicit Line(int n) : f(n), d(n), v(n), z(n + 1) {}
};

/// 1-D squared distance transform of sampled function `f` at sorted positions `p`:
/// d[q] = min_r (p[q] - p[r])^2 + f[r]. Infinite samples are no parabola at all.
/// Felzenszwalb & Huttenlocher's lower envelope, written for arbitrary positions
/// (the intersection of parabolas r < q is ((f_q + p_q^2) - (f_r + p_r^2)) / (2 (p_q - p_r))).
void transform_line(const double* p, int n, Line& L) {
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (!(L.f[q] < kInf)) continue;
    const double hq = L.f[q] + p[q] * p[q];
    if (k < 0) {
      k = 0;
      L.v[0] = q;
      L.z[0] = -kInf;
      L.z[1] = kInf;
      continue;
    }
    const auto meet = [&](int r) { return (hq - (L.f[r] + p[r] * p[r])) / (2.0 * (p[q] - p[r])); };
    double s = meet(L.v[k]);
    while (s <= L.z[k]) {  // z[0] == -inf ends the loop at k == 0
      --k;
      s = meet(L.v[k]);
    }
    ++k;
    L.v[k] = q;
    L.z[k] = s;
    L.z[k + 1] = kInf;
  }
  if (k < 0) {
    for (int q = 0; q < n; ++q) L.d[q] = kInf;
    return;
  }
  int j = 0;
  for (int q = 0; q < n; ++q) {
    while (L.z[j + 1] < p[q]) ++j;
    const double dp = p[q] - p[L.v[j]];
    L.d[q] = dp * dp + L.f[L.v[j]];
  }
}

/// Runs transform_line along one axis of the nx*ny*nz buffer `g` in place.
/// `axis` 0 = i, 1 = j, 2 = k; `pos` holds the sample positions along it (mm).
void transform_axis(std::vector<double>& g, int nx, int ny, int nz, int axis, const std::vector<double>& pos) {
  const int n = axis == 0 ? nx : (axis == 1 ? ny : nz);
  const std::size_t stride = axis == 0 ? 1 : (axis == 1 ? static_cast<std::size_t>(nx)
                                                        : static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny));
  // Lines are enumerated by the two other indices (a fast, b slow).
  const int na = axis == 0 ? ny : nx;
  const int nb = axis == 2 ? ny : nz;
  const std::size_t lines = static_cast<std::size_t>(na) * static_cast<std::size_t>(nb);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, lines, 64), [&](const tbb::blocked_range<std::size_t>& range) {
    Line L(n);
    for (std::size_t line = range.begin(); line != range.end(); ++line) {
      const std::size_t a = line % static_cast<std::size_t>(na);
      const std::size_t b = line / static_cast<std::size_t>(na);
      std::size_t base = 0;
      if (axis == 0) base = static_cast<std::size_t>(nx) * (a + static_cast<std::size_t>(ny) * b);
      else if (axis == 1) base = a + static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny) * b;
      else base = a + static_cast<std::size_t>(nx) * b;
      for (int q = 0; q < n; ++q) L.f[q] = g[base + stride * static_cast<std::size_t>(q)];
      transform_line(pos.data(), n, L);
      for (int q = 0; q < n; ++q) g[base + stride * static_cast<std::size_t>(q)] = L.d[q];
    }
  });
}

/// Squared EDT to voxels whose label is (!= 0) == `feature_nonzero`.
std::vector<double> edt2(const Mask& mask, bool feature_nonzero) {
  const Grid& G = mask.grid;
  const std::size_t n = G.voxel_count();
  check_allocation(saturating_mul(n, sizeof(double) + sizeof(float)), "signed_distance_mm: distance buffer");
  std::vector<double> g(n);
  for (std::size_t v = 0; v < n; ++v) g[v] = ((mask.labels[v] != 0) == feature_nonzero) ? 0.0 : kInf;
  std::vector<double> px(static_cast<std::size_t>(G.nx)), py(static_cast<std::size_t>(G.ny));
  for (int i = 0; i < G.nx; ++i) px[static_cast<std::size_t>(i)] = i * G.spacing_x_mm;
  for (int j = 0; j < G.ny; ++j) py[static_cast<std::size_t>(j)] = j * G.spacing_y_mm;
  // The transform is separable, so the axis order does not change the (exact) result.
  transform_axis(g, G.nx, G.ny, G.nz, 0, px);
  transform_axis(g, G.nx, G.ny, G.nz, 1, py);
  if (G.nz > 1) transform_axis(g, G.nx, G.ny, G.nz, 2, G.slice_z_mm);
  return g;
}

}  // namespace

std::vector<float> squared_distance_mm2(const Mask& mask) {
  check_mask(mask, "squared_distance_mm2");
  const std::vector<double> g = edt2(mask, true);
  std::vector<float> out(g.size());
  for (std::size_t v = 0; v < g.size(); ++v) out[v] = static_cast<float>(g[v]);
  return out;
}

std::vector<float> signed_distance_mm(const Mask& mask) {
  check_mask(mask, "signed_distance_mm");
  // One double buffer at a time, each written into the float output for the voxels it
  // decides: 12 bytes a voxel at the peak instead of 16 + 4 (the same values).
  std::vector<float> out(mask.labels.size());
  {
    const std::vector<double> to_inside = edt2(mask, true);  // distance of outside voxels to the mask
    for (std::size_t v = 0; v < out.size(); ++v)
      if (mask.labels[v] == 0) out[v] = static_cast<float>(std::sqrt(to_inside[v]));
  }
  {
    const std::vector<double> to_outside = edt2(mask, false);  // distance of mask voxels to the background
    for (std::size_t v = 0; v < out.size(); ++v)
      if (mask.labels[v] != 0) out[v] = static_cast<float>(-std::sqrt(to_outside[v]));
  }
  return out;
}

BoxField signed_distance_near_mm(const Mask& mask, int margin_voxels) {
  check_mask(mask, "signed_distance_near_mm");
  if (margin_voxels < 1)
    throw InvalidParameter("signed_distance_near_mm: margin_voxels must be >= 1, got " + std::to_string(margin_voxels));
  BoxField out;
  out.box = foreground_box(mask, margin_voxels);
  if (out.box.empty()) return out;
  out.values = out.box == VoxelBox::whole(mask.grid) ? signed_distance_mm(mask) : signed_distance_mm(crop_mask(mask, out.box));
  return out;
}

}  // namespace ctmesh::segment
