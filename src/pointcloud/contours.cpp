#include "pointcloud/contours.h"

#include "core/errors.h"
#include "core/stats.h"
#include "core/timer.h"
#include "pointcloud/knn.h"

#include <nlohmann/json.hpp>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <string>

namespace ctmesh::pointcloud {

namespace {

// Magnitude given to voxels whose field sign disagrees with the mask (field units). Small
// enough that the crossing on an edge towards a well-defined neighbour lands at the voxel.
constexpr float kClampMagnitude = 1e-4f;

// Exact 1-D squared Euclidean distance transform (Felzenszwalb & Huttenlocher 2012) of
// f sampled at step w (mm); f = 0 at sites, +inf elsewhere.
void edt_1d(const std::vector<double>& f, std::vector<double>& d, double w, std::vector<int>& v,
            std::vector<double>& z) {
  const int n = static_cast<int>(f.size());
  const double inf = std::numeric_limits<double>::infinity();
  int k = -1;
  for (int q = 0; q < n; ++q) {
    if (!std::isfinite(f[static_cast<std::size_t>(q)])) continue;
    while (k >= 0) {
      const int p = v[static_cast<std::size_t>(k)];
      const double s = ((f[static_cast<std::size_t>(q)] + q * q * w * w) - (f[static_cast<std::size_t>(p)] + p * p * w * w)) /
                       (2.0 * w * w * (q - p));
      if (s <= z[static_cast<std::size_t>(k)]) { --k; continue; }
      break;
    }
    ++k;
    v[static_cast<std::size_t>(k)] = q;
    z[static_cast<std::size_t>(k)] = k == 0 ? -inf : ((f[static_cast<std::size_t>(q)] + q * q * w * w) -
                                                       (f[static_cast<std::size_t>(v[static_cast<std::size_t>(k - 1)])] +
                                                        v[static_cast<std::size_t>(k - 1)] * v[static_cast<std::size_t>(k - 1)] * w * w)) /
                                                          (2.0 * w * w * (q - v[static_cast<std::size_t>(k - 1)]));
    z[static_cast<std::size_t>(k + 1)] = inf;
  }
  if (k < 0) { std::fill(d.begin(), d.end(), inf); return; }
  int j = 0;
  for (int q = 0; q < n; ++q) {
    while (z[static_cast<std::size_t>(j + 1)] < q) ++j;
    const int p = v[static_cast<std::size_t>(j)];
    d[static_cast<std::size_t>(q)] = (q - p) * (q - p) * w * w + f[static_cast<std::size_t>(p)];
  }
}

// Squared distance (mm²) from every pixel of an nx × ny slice to the nearest site.
std::vector<double> edt_2d(const std::vector<char>& site, int nx, int ny, double sx, double sy) {
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> out(site.size());
  const int m = std::max(nx, ny);
  std::vector<double> f(static_cast<std::size_t>(m)), d(static_cast<std::size_t>(m)), z(static_cast<std::size_t>(m) + 1);
  std::vector<int> v(static_cast<std::size_t>(m));
  f.resize(static_cast<std::size_t>(nx)); d.resize(static_cast<std::size_t>(nx));
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) f[static_cast<std::size_t>(i)] = site[static_cast<std::size_t>(i + nx * j)] ? 0.0 : inf;
    edt_1d(f, d, sx, v, z);
    for (int i = 0; i < nx; ++i) out[static_cast<std::size_t>(i + nx * j)] = d[static_cast<std::size_t>(i)];
  }
  f.resize(static_cast<std::size_t>(ny)); d.resize(static_cast<std::size_t>(ny));
  for (int i = 0; i < nx; ++i) {
    for (int j = 0; j < ny; ++j) f[static_cast<std::size_t>(j)] = out[static_cast<std::size_t>(i + nx * j)];
    edt_1d(f, d, sy, v, z);
    for (int j = 0; j < ny; ++j) out[static_cast<std::size_t>(i + nx * j)] = d[static_cast<std::size_t>(j)];
  }
  return out;
}

// 2-D signed distance (mm, negative inside) of one mask slice to its boundary, on a grid
// padded by one background pixel on every side (outside the grid is background). A pixel
// centre next to the boundary is half a pixel from it, hence the - h/2.
std::vector<double> signed_distance_2d(const Mask& mask, int k) {
  const Grid& g = mask.grid;
  const int W = g.nx + 2, H = g.ny + 2;
  std::vector<char> in(static_cast<std::size_t>(W) * H, 0), out(static_cast<std::size_t>(W) * H, 1);
  for (int j = 0; j < g.ny; ++j)
    for (int i = 0; i < g.nx; ++i)
      if (mask.at(i, j, k)) {
        in[static_cast<std::size_t>((i + 1) + W * (j + 1))] = 1;
        out[static_cast<std::size_t>((i + 1) + W * (j + 1))] = 0;
      }
  const std::vector<double> d_to_in = edt_2d(in, W, H, g.spacing_x_mm, g.spacing_y_mm);
  const std::vector<double> d_to_out = edt_2d(out, W, H, g.spacing_x_mm, g.spacing_y_mm);
  const double half = 0.5 * std::min(g.spacing_x_mm, g.spacing_y_mm);
  std::vector<double> s(static_cast<std::size_t>(g.nx) * g.ny);
  for (int j = 0; j < g.ny; ++j)
    for (int i = 0; i < g.nx; ++i) {
      const std::size_t p = static_cast<std::size_t>((i + 1) + W * (j + 1));
      s[static_cast<std::size_t>(i + g.nx * j)] = in[p] ? -(std::sqrt(d_to_out[p]) - half) : (std::sqrt(d_to_in[p]) - half);
    }
  return s;
}

bool slice_has_selected(const Mask& mask, int k) {
  const std::size_t first = mask.grid.index(0, 0, k), count = static_cast<std::size_t>(mask.grid.nx) * mask.grid.ny;
  const auto begin = mask.labels.begin() + static_cast<std::ptrdiff_t>(first);
  return std::any_of(begin, begin + static_cast<std::ptrdiff_t>(count), [](auto l) { return l != 0; });
}

struct SliceOutput {
  std::vector<Eigen::Vector3d> points, normals;
  std::vector<PointSource> source;
  std::vector<int> slice;
  std::vector<int> local_contour;  // contour index within this slice output, -1 otherwise
  std::vector<Contour> contours;   // `first` relative to this slice output
  std::size_t holes = 0, open_chains = 0;
  std::size_t partial_volume_gaps = 0;  // gap samples placed by the partial-volume height
  std::size_t thin_gaps = 0;            // gap samples of columns with bone in one slice
};

// Marching squares of one slice of the (sign-consistent) field `f` at level 0; f > 0 inside.
void trace_slice(const Grid& g, const std::vector<float>& f, int k, SliceOutput& out) {
  const int nx = g.nx, ny = g.ny;
  const int W = nx + 2;  // padded index I = i + 1 in [0, nx + 1]
  auto val = [&](int I, int J) -> double {
    const int i = std::clamp(I - 1, 0, nx - 1), j = std::clamp(J - 1, 0, ny - 1);
    const double v = f[g.index(i, j, k)];
    if (I - 1 == i && J - 1 == j) return v;
    return -std::abs(v);  // outside the grid: background, crossing half a pixel beyond a bone pixel
  };
  // Edge ids: horizontal edge (I,J)-(I+1,J) -> 2 (J W + I); vertical (I,J)-(I,J+1) -> 2 (J W + I) + 1.
  auto hedge = [&](int I, int J) { return 2 * (J * W + I); };
  auto vedge = [&](int I, int J) { return 2 * (J * W + I) + 1; };
  auto edge_point = [&](int id) -> Eigen::Vector2d {
    const int cell = id / 2, I = cell % W, J = cell / W;
    const bool vertical = id % 2 == 1;
    const int I2 = vertical ? I : I + 1, J2 = vertical ? J + 1 : J;
    const double fa = val(I, J), fb = val(I2, J2);
    const double t = fa / (fa - fb);
    return {((I - 1) + t * (I2 - I)) * g.spacing_x_mm, ((J - 1) + t * (J2 - J)) * g.spacing_y_mm};
  };
  std::vector<std::pair<int, int>> seg;  // directed: bone on the left
  for (int J = 0; J <= ny; ++J) {
    for (int I = 0; I <= nx; ++I) {
      const double c[4] = {val(I, J), val(I + 1, J), val(I + 1, J + 1), val(I, J + 1)};
      const bool in[4] = {c[0] >= 0, c[1] >= 0, c[2] >= 0, c[3] >= 0};
      const int code = in[0] | (in[1] << 1) | (in[2] << 2) | (in[3] << 3);
      if (code == 0 || code == 15) continue;
      // Edge e between corner e and corner (e+1)%4: e0 bottom, e1 right, e2 top, e3 left.
      const int eid[4] = {hedge(I, J), vedge(I + 1, J), hedge(I, J + 1), vedge(I, J)};
      const Eigen::Vector2d corner[4] = {{double(I), double(J)}, {double(I + 1), double(J)}, {double(I + 1), double(J + 1)}, {double(I), double(J + 1)}};
      auto add = [&](int ea, int eb, int ref_corner) {
        // Orient so that the inside corners are on the left: test against one corner that is
        // on a known side of this segment (the corner cut off, or any corner for 2 crossings).
        Eigen::Vector2d pa = edge_point(eid[ea]), pb = edge_point(eid[eb]);
        const Eigen::Vector2d pc(corner[ref_corner].x() - 1, corner[ref_corner].y() - 1);
        pa.x() /= g.spacing_x_mm; pa.y() /= g.spacing_y_mm; pb.x() /= g.spacing_x_mm; pb.y() /= g.spacing_y_mm;
        const Eigen::Vector2d d = pb - pa, r = pc - pa;
        const double cross = d.x() * r.y() - d.y() * r.x();
        const bool left = cross > 0;
        if (left == in[ref_corner]) seg.emplace_back(eid[ea], eid[eb]);
        else seg.emplace_back(eid[eb], eid[ea]);
      };
      std::vector<int> crossing;
      for (int e = 0; e < 4; ++e)
        if (in[e] != in[(e + 1) % 4]) crossing.push_back(e);
      if (crossing.size() == 2) {
        // The corner shared by the two crossed edges, if adjacent, is the one cut off;
        // otherwise (opposite edges) any corner is on a known side.
        const int a = crossing[0], b = crossing[1];
        int ref = (b == a + 1) ? b : (a == 0 && b == 3) ? 0 : a;
        add(a, b, ref);
      } else {
        const double centre = 0.25 * (c[0] + c[1] + c[2] + c[3]);
        const bool centre_in = centre >= 0;
        if (centre_in == in[0]) {
          // c0 and c2 connected through the centre: cut off c1 (edges 0,1) and c3 (edges 2,3).
          add(0, 1, 1);
          add(2, 3, 3);
        } else {
          add(3, 0, 0);
          add(1, 2, 2);
        }
      }
    }
  }
  if (seg.empty()) return;
  std::sort(seg.begin(), seg.end());
  std::vector<char> used(seg.size(), 0);
  auto find_from = [&](int id) -> int {
    auto it = std::lower_bound(seg.begin(), seg.end(), std::make_pair(id, std::numeric_limits<int>::min()));
    if (it == seg.end() || it->first != id) return -1;
    return static_cast<int>(it - seg.begin());
  };
  const double z = g.slice_z_mm[static_cast<std::size_t>(k)];
  for (std::size_t s0 = 0; s0 < seg.size(); ++s0) {
    if (used[s0]) continue;
    std::vector<int> chain;
    int s = static_cast<int>(s0);
    bool closed = false;
    while (s >= 0 && !used[static_cast<std::size_t>(s)]) {
      used[static_cast<std::size_t>(s)] = 1;
      chain.push_back(seg[static_cast<std::size_t>(s)].first);
      const int to = seg[static_cast<std::size_t>(s)].second;
      if (to == seg[s0].first) { closed = true; break; }
      s = find_from(to);
    }
    if (!closed || chain.size() < 3) { ++out.open_chains; continue; }
    std::vector<Eigen::Vector2d> pts;
    pts.reserve(chain.size());
    for (int id : chain) pts.push_back(edge_point(id));
    double area2 = 0;
    const std::size_t n = pts.size();
    for (std::size_t v = 0; v < n; ++v) {
      const Eigen::Vector2d& a = pts[v];
      const Eigen::Vector2d& b = pts[(v + 1) % n];
      area2 += a.x() * b.y() - a.y() * b.x();
    }
    Contour c;
    c.slice = k;
    c.first = out.points.size();
    c.count = n;
    c.signed_area_mm2 = 0.5 * area2;
    if (c.signed_area_mm2 < 0) ++out.holes;
    const int cid = static_cast<int>(out.contours.size());
    out.contours.push_back(c);
    for (std::size_t v = 0; v < n; ++v) {
      const Eigen::Vector2d t = pts[(v + 1) % n] - pts[(v + n - 1) % n];
      Eigen::Vector3d nrm(t.y(), -t.x(), 0.0);  // right of travel = outward (bone on the left)
      const double len = nrm.norm();
      nrm = len > 0 ? Eigen::Vector3d(nrm / len) : Eigen::Vector3d::UnitX();
      out.points.emplace_back(pts[v].x(), pts[v].y(), z);
      out.normals.push_back(nrm);
      out.source.push_back(PointSource::contour);
      out.slice.push_back(k);
      out.local_contour.push_back(cid);
    }
  }
}

double grad_component(const std::vector<float>& f, const Grid& g, int i, int j, int k, int axis) {
  const int n[3] = {g.nx, g.ny, g.nz};
  int c[3] = {i, j, k};
  const int lo = std::max(c[axis] - 1, 0), hi = std::min(c[axis] + 1, n[axis] - 1);
  if (lo == hi) return 0.0;
  int a[3] = {i, j, k}, b[3] = {i, j, k};
  a[axis] = lo;
  b[axis] = hi;
  const double fa = f[g.index(a[0], a[1], a[2])], fb = f[g.index(b[0], b[1], b[2])];
  double step;
  if (axis == 0) step = (hi - lo) * g.spacing_x_mm;
  else if (axis == 1) step = (hi - lo) * g.spacing_y_mm;
  else step = g.slice_z_mm[static_cast<std::size_t>(hi)] - g.slice_z_mm[static_cast<std::size_t>(lo)];
  return (fb - fa) / step;
}


// Exact in-plane distance from a column to the sub-pixel contours of one slice: nearest
// vertices from a kd-tree, then the polyline segments on either side of them.
class SliceContourDistance {
 public:
  explicit SliceContourDistance(const SliceOutput& s) : s_(s), tree_(flat(s)) {}
  bool empty() const { return s_.points.empty(); }
  /// Unsigned distance (mm) and the closest contour point of (x, y).
  double distance(const Eigen::Vector2d& q, Eigen::Vector2d* closest) const {
    double best = std::numeric_limits<double>::infinity();
    for (const Neighbour& nb : tree_.knn(Eigen::Vector3d(q.x(), q.y(), 0.0), 3)) {
      const std::size_t v = static_cast<std::size_t>(nb.index);
      const Contour& c = s_.contours[static_cast<std::size_t>(s_.local_contour[v])];
      const std::size_t local = v - c.first;
      const std::size_t prev = c.first + (local + c.count - 1) % c.count, next = c.first + (local + 1) % c.count;
      for (std::size_t other : {prev, next}) {
        const Eigen::Vector2d a = s_.points[v].head<2>(), b = s_.points[other].head<2>();
        const Eigen::Vector2d ab = b - a;
        const double len2 = ab.squaredNorm();
        const double t = len2 > 0 ? std::clamp((q - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
        const Eigen::Vector2d p = a + t * ab;
        const double d = (q - p).norm();
        if (d < best) {
          best = d;
          if (closest) *closest = p;
        }
      }
    }
    return best;
  }

 private:
  static std::vector<Eigen::Vector3d> flat(const SliceOutput& s) {
    std::vector<Eigen::Vector3d> pts;
    pts.reserve(s.points.size());
    for (const auto& p : s.points) pts.emplace_back(p.x(), p.y(), 0.0);
    return pts;
  }
  const SliceOutput& s_;
  KdTree tree_;
};

// Relative noise of the grey values (ContourReport::relative_noise): 1.4826 MAD of neighbouring
// differences / √2 deep inside the selection (more than two pixels from the slice's contour,
// inside in the neighbouring slices too), over the median there minus the median of a shell
// 2–4 pixels outside; every second pixel. `f` > 0 inside, `sd` the per-slice signed distances
// (mm, empty for slices without bone), `h` the larger pixel spacing. NaN with too few voxels.
double relative_noise(const Volume& volume, const std::vector<float>& f, const std::vector<std::vector<double>>& sd,
                      double h) {
  const Grid& g = volume.grid;
  const double none = std::numeric_limits<double>::quiet_NaN();
  if (g.nz < 3) return none;
  struct Samples {
    std::vector<double> deep, diff, shell;
  };
  std::vector<Samples> per(static_cast<std::size_t>(g.nz));
  const auto& vals = volume.values;
  tbb::parallel_for(1, g.nz - 1, [&](int k) {
    const std::vector<double>& m = sd[static_cast<std::size_t>(k)];
    if (m.empty()) return;
    Samples& out = per[static_cast<std::size_t>(k)];
    auto deep_at = [&](int i, int j) {
      return m[static_cast<std::size_t>(i + g.nx * j)] < -2.0 * h && f[g.index(i, j, k - 1)] > 0 && f[g.index(i, j, k + 1)] > 0;
    };
    for (int j = 0; j < g.ny; j += 2)
      for (int i = 0; i + 1 < g.nx; i += 2) {
        const double d = m[static_cast<std::size_t>(i + g.nx * j)];
        if (d > 2.0 * h && d < 4.0 * h) {
          out.shell.push_back(vals[g.index(i, j, k)]);
        } else if (deep_at(i, j)) {
          out.deep.push_back(vals[g.index(i, j, k)]);
          if (deep_at(i + 1, j)) out.diff.push_back(vals[g.index(i + 1, j, k)] - vals[g.index(i, j, k)]);
        }
      }
  });
  std::vector<double> deep, diff, shell;
  for (const Samples& p : per) {
    deep.insert(deep.end(), p.deep.begin(), p.deep.end());
    diff.insert(diff.end(), p.diff.begin(), p.diff.end());
    shell.insert(shell.end(), p.shell.begin(), p.shell.end());
  }
  if (deep.size() < 32 || diff.size() < 32 || shell.size() < 32) return none;
  const double contrast = median(std::move(deep)) - median(std::move(shell));
  const double centre = median(diff);
  for (double& d : diff) d = std::abs(d - centre);
  const double sigma = 1.4826 * median(std::move(diff)) / std::sqrt(2.0);
  return contrast > 0 ? sigma / contrast : none;
}

}  // namespace

void ContourParams::validate() const {
  if (!std::isfinite(iso_value))
    throw InvalidParameter("ContourParams.iso_value must be finite, got " + std::to_string(iso_value));
  if (!(dense_gap_max_relative_noise >= 0) || !std::isfinite(dense_gap_max_relative_noise))
    throw InvalidParameter("ContourParams.dense_gap_max_relative_noise must be >= 0 and finite, got " +
                           std::to_string(dense_gap_max_relative_noise));
  if (sample_stride_px < 1)
    throw InvalidParameter("ContourParams.sample_stride_px must be >= 1, got " + std::to_string(sample_stride_px));
}

nlohmann::json to_json(const ContourReport& r) {
  return {{"slices_with_contours", r.slices_with_contours}, {"contours", r.contours}, {"holes", r.holes},
          {"open_chains", r.open_chains}, {"contour_points", r.contour_points}, {"gap_points", r.gap_points},
          {"gap_points_partial_volume", r.gap_points_partial_volume}, {"gap_points_thin", r.gap_points_thin},
          {"cap_points", r.cap_points}, {"rim_points", r.rim_points}, {"sign_disagreements", r.sign_disagreements},
          {"relative_noise", std::isfinite(r.relative_noise) ? nlohmann::json(r.relative_noise) : nlohmann::json(nullptr)},
          {"dense_gap_samples", r.dense_gap_samples},
          {"level_set_negated", r.level_set_negated}, {"seconds", r.seconds}};
}

ContourResult extract_points(const Volume& volume, const Mask& selected, const std::vector<float>* level_set,
                             const ContourParams& params) {
  params.validate();
  Stopwatch clock;
  const Grid& g = volume.grid;
  g.validate("extract_points: volume grid");
  const std::string where = volume.source.empty() ? std::string("volume") : volume.source;
  if (selected.grid.nx != g.nx || selected.grid.ny != g.ny || selected.grid.nz != g.nz ||
      selected.labels.size() != g.voxel_count())
    throw InvalidInput("extract_points: " + where + ": the mask grid does not match the volume grid");
  if (volume.values.size() != g.voxel_count())
    throw InvalidInput("extract_points: " + where + ": sample count does not match the grid");
  using Source = ContourParams::Source;
  if (params.source == Source::level_set && (level_set == nullptr || level_set->size() != g.voxel_count()))
    throw InvalidInput("extract_points: " + where + ": level_set source needs a level set of " +
                       std::to_string(g.voxel_count()) + " values");

  ContourResult result;
  // Sign-consistent field: f > 0 inside the selected mask, f < 0 outside.
  const std::size_t nv = g.voxel_count();
  std::vector<float> f(nv);
  float level_sign = 1.0f;
  if (params.source == Source::level_set) {
    // Detect the convention: the sign that agrees with the mask on more voxels is "inside".
    std::size_t agree = 0, disagree = 0;
    for (std::size_t v = 0; v < nv; ++v) {
      const bool in = selected.labels[v] != 0;
      const float p = (*level_set)[v];
      if ((p > 0) == in) ++agree; else ++disagree;
    }
    if (disagree > agree) { level_sign = -1.0f; result.report.level_set_negated = true; }
  }
  std::size_t disagreements = 0;
  for (std::size_t v = 0; v < nv; ++v) {
    const bool in = selected.labels[v] != 0;
    float raw;
    switch (params.source) {
      case Source::grey: raw = static_cast<float>(volume.values[v] - params.iso_value); break;
      case Source::level_set: raw = level_sign * (*level_set)[v]; break;
      default: raw = in ? 0.5f : -0.5f; break;
    }
    if (in && !(raw > 0)) { raw = kClampMagnitude; ++disagreements; }
    if (!in && !(raw < 0)) { raw = -kClampMagnitude; ++disagreements; }
    f[v] = raw;
  }
  result.report.sign_disagreements = disagreements;

  // Per-slice 2-D signed distances (gap gating, mask-source gap heights, cap interior test).
  const bool need_sd = params.gap_samples || params.cap_samples;
  std::vector<std::vector<double>> sd(static_cast<std::size_t>(g.nz));
  std::vector<SliceOutput> slices(static_cast<std::size_t>(g.nz));
  tbb::parallel_for(0, g.nz, [&](int k) {
    trace_slice(g, f, k, slices[static_cast<std::size_t>(k)]);
    // A slice without selected pixels has +infinity everywhere (signed_distance_2d's value):
    // kept as an empty map, read as +infinity by sd_at (most slices of a large volume).
    if (need_sd && slice_has_selected(selected, k)) sd[static_cast<std::size_t>(k)] = signed_distance_2d(selected, k);
  });

  const double h = std::max(g.spacing_x_mm, g.spacing_y_mm);
  const int stride = params.sample_stride_px;

  if (params.gap_samples && params.source != Source::mask)
    result.report.relative_noise = relative_noise(volume, f, sd, h);
  const bool dense =
      std::isfinite(result.report.relative_noise) && result.report.relative_noise <= params.dense_gap_max_relative_noise;
  result.report.dense_gap_samples = dense;
  auto keep_sparse = [&](int i, int j, double dist) { return dist <= 2.0 * stride * h || (i % stride == 0 && j % stride == 0); };
  auto sd_at = [&](int k, int i, int j) {
    const std::vector<double>& m = sd[static_cast<std::size_t>(k)];
    return m.empty() ? std::numeric_limits<double>::infinity() : m[static_cast<std::size_t>(i + g.nx * j)];
  };
  auto sd_grad = [&](int k, int i, int j) {
    const int i0 = std::max(i - 1, 0), i1 = std::min(i + 1, g.nx - 1), j0 = std::max(j - 1, 0), j1 = std::min(j + 1, g.ny - 1);
    const double gx = i1 > i0 ? (sd_at(k, i1, j) - sd_at(k, i0, j)) / ((i1 - i0) * g.spacing_x_mm) : 0.0;
    const double gy = j1 > j0 ? (sd_at(k, i, j1) - sd_at(k, i, j0)) / ((j1 - j0) * g.spacing_y_mm) : 0.0;
    return Eigen::Vector2d(gx, gy);
  };

  // Gap samples between slices k and k+1 (§4.3), into slice k's output for a stable order.
  std::vector<SliceOutput> gaps(static_cast<std::size_t>(g.nz));
  if (params.gap_samples && g.nz >= 2) {
    std::vector<std::unique_ptr<SliceContourDistance>> dist(static_cast<std::size_t>(g.nz));
    const bool subpixel = params.source != Source::mask && params.gap_height != ContourParams::GapHeight::field_linear;
    if (subpixel)
      tbb::parallel_for(0, g.nz, [&](int k) {
        dist[static_cast<std::size_t>(k)] = std::make_unique<SliceContourDistance>(slices[static_cast<std::size_t>(k)]);
      });
    tbb::parallel_for(0, g.nz - 1, [&](int k) {
      SliceOutput& out = gaps[static_cast<std::size_t>(k)];
      const double z0 = g.slice_z_mm[static_cast<std::size_t>(k)], z1 = g.slice_z_mm[static_cast<std::size_t>(k) + 1];
      const double dz = z1 - z0;
      const bool both = subpixel && !dist[static_cast<std::size_t>(k)]->empty() && !dist[static_cast<std::size_t>(k) + 1]->empty();
      for (int j = 0; j < g.ny; ++j)
        for (int i = 0; i < g.nx; ++i) {
          const double f0 = f[g.index(i, j, k)], f1 = f[g.index(i, j, k + 1)];
          if ((f0 > 0) == (f1 > 0)) continue;
          double s0 = sd_at(k, i, j), s1 = sd_at(k + 1, i, j);
          Eigen::Vector2d g0 = sd_grad(k, i, j), g1 = sd_grad(k + 1, i, j);
          const Eigen::Vector2d q(i * g.spacing_x_mm, j * g.spacing_y_mm);
          // Lagrange interpolation of S(z) through up to 4 slices (k-1 .. k+2) with contours:
          // linear interpolation of a convex shape's distances lies inside it (a chord), the
          // cubic removes that bias to O(Δz⁴).
          int m_lo = k, m_hi = k + 1;
          double sv[4], zv[4];
          Eigen::Vector2d gv[4];
          int m_count = 0;
          if (both) {
            m_lo = (k >= 1 && !dist[static_cast<std::size_t>(k) - 1]->empty()) ? k - 1 : k;
            m_hi = (k + 2 < g.nz && !dist[static_cast<std::size_t>(k) + 2]->empty()) ? k + 2 : k + 1;
            for (int m = m_lo; m <= m_hi; ++m) {
              // Sub-pixel signed distances to the grey contours (negative inside); the unit
              // gradient points from the closest contour point outward.
              Eigen::Vector2d c = Eigen::Vector2d::Zero();
              const double d = dist[static_cast<std::size_t>(m)]->distance(q, &c);
              const bool inside = f[g.index(i, j, m)] > 0;
              sv[m_count] = inside ? -d : d;
              gv[m_count] = d > 0 ? Eigen::Vector2d((inside ? -1.0 : 1.0) * (q - c) / d) : Eigen::Vector2d::Zero();
              zv[m_count] = g.slice_z_mm[static_cast<std::size_t>(m)];
              ++m_count;
            }
            s0 = sv[k - m_lo];
            s1 = sv[k + 1 - m_lo];
            g0 = gv[k - m_lo];
            g1 = gv[k + 1 - m_lo];
          }
          const double far = std::max(std::abs(s0), std::abs(s1));
          // Bone in one slice of this column only (tissue in the slices on both sides): a plate
          // or a process's end thinner than about two slice steps, whose few samples all count.
          const int beyond = f0 > 0 ? k - 1 : k + 2;
          const bool thin = params.dense_thin_columns && beyond >= 0 && beyond < g.nz && !(f[g.index(i, j, beyond)] > 0);
          // A wall (both contours within a pixel) is sampled by the slice contours, but not its
          // bulge between them: at a process's rounded end a 1 mm radius lies 0.12 mm outside
          // the chord of two 1 mm slices. With low noise (dense_gap_max_relative_noise) or in
          // a thin column every column is sampled, walls and rims included; else walls are
          // left out and only the rim columns near both contours are kept densely.
          const bool all = dense || thin;
          if (!all && far <= h) continue;
          if (!keep_sparse(i, j, all ? std::min(std::abs(s0), std::abs(s1)) : far)) continue;
          double t;
          Eigen::Vector3d n;
          // Partial-volume height (grey source): with slice voxels spanning the midpoints
          // between slice centres, the bone fraction of the column summed over the two voxels
          // k, k+1 is the height of the surface above voxel k's lower boundary (exact for a
          // plane under box slice profiles and any symmetric blur that stays in the window).
          // Bone and tissue levels come from the window ends k-1 and k+2.
          double pv_z = std::numeric_limits<double>::quiet_NaN();
          if (params.source == Source::grey && params.gap_height == ContourParams::GapHeight::partial_volume && k >= 1 &&
              k + 2 < g.nz) {
            const auto& zs = g.slice_z_mm;
            const std::size_t kk = static_cast<std::size_t>(k);
            const bool in_below = f0 > 0;
            const double vin = f[g.index(i, j, in_below ? k - 1 : k + 2)], vout = f[g.index(i, j, in_below ? k + 2 : k - 1)];
            // The model holds for one edge in the window: the column runs monotonically from
            // bone to tissue. A thin plate or a rib (bone in one or two slices) does not, and its
            // window ends are not the bone and tissue levels.
            const double fa = f[g.index(i, j, k - 1)], fd = f[g.index(i, j, k + 2)];
            // Monotonic within the noise: two voxels at the same level (both bone at a flat top,
            // both tissue beyond it) differ by the noise only, so the comparisons allow a tenth
            // of the contrast. *Measured* (vertebra phantom, 1 mm slices, 20 HU): compared
            // exactly, about half of the gap samples fell back to the linear crossing, and the
            // mesh's mean distance to the truth was 0.021–0.023 mm against 0.015–0.016 mm.
            const double tol = 0.1 * std::abs(vin - vout);
            const bool one_edge = in_below ? (fa >= f0 - tol && f1 >= fd - tol) : (fa <= f0 + tol && f1 <= fd + tol);
            if (vin > 0 && vout < 0 && one_edge) {
              auto frac = [&](double v) { return std::clamp((v - vout) / (vin - vout), 0.0, 1.0); };
              const double tk = 0.5 * (zs[kk + 1] - zs[kk - 1]), tk1 = 0.5 * (zs[kk + 2] - zs[kk]);
              double zr = in_below ? 0.5 * (zs[kk - 1] + zs[kk]) + frac(f0) * tk + frac(f1) * tk1
                                   : 0.5 * (zs[kk + 1] + zs[kk + 2]) - frac(f1) * tk1 - frac(f0) * tk;
              // That is the half-level boundary; the in-plane contours lie at the threshold. Under
              // the box slice profile the threshold's crossing is (½ − τ)·Δz farther out, τ the
              // threshold's place between the tissue and bone levels (0 where it is the midpoint).
              const double tau = std::clamp(-vout / (vin - vout), 0.0, 1.0);
              const double shift = (0.5 - tau) * 0.5 * (tk + tk1);
              zr += in_below ? shift : -shift;
              if (zr >= z0 - 0.5 * tk && zr <= z1 + 0.5 * tk1) pv_z = zr;
            }
          }
          if (both && m_count > 2) {
            // Root of the Lagrange interpolant in [z_k, z_{k+1}] (signs differ at the ends) by
            // bisection, then its gradient: weights on the in-plane gradients, derivative in z.
            auto interp = [&](double z, double* ds, Eigen::Vector2d* gxy) {
              double val = 0, der = 0;
              Eigen::Vector2d gg = Eigen::Vector2d::Zero();
              for (int a = 0; a < m_count; ++a) {
                double L = 1, dL = 0;
                for (int b = 0; b < m_count; ++b) {
                  if (b == a) continue;
                  const double inv = 1.0 / (zv[a] - zv[b]);
                  dL = dL * (z - zv[b]) * inv + L * inv;
                  L *= (z - zv[b]) * inv;
                }
                val += L * sv[a];
                der += dL * sv[a];
                gg += L * gv[a];
              }
              if (ds) *ds = der;
              if (gxy) *gxy = gg;
              return val;
            };
            double lo = z0, hi = z1;
            const bool lo_neg = s0 < 0;
            for (int it = 0; it < 40; ++it) {
              const double mid = 0.5 * (lo + hi);
              if ((interp(mid, nullptr, nullptr) < 0) == lo_neg) lo = mid; else hi = mid;
            }
            const double zr = 0.5 * (lo + hi);
            double dsdz;
            Eigen::Vector2d gxy;
            interp(zr, &dsdz, &gxy);
            t = (zr - z0) / dz;
            n = Eigen::Vector3d(gxy.x(), gxy.y(), dsdz);
          } else if (both || (params.source == Source::mask && std::isfinite(s0) && std::isfinite(s1))) {
            // Shape-based interpolation: zero of (1-t) S_k + t S_{k+1}; S positive outside.
            t = s0 / (s0 - s1);
            const Eigen::Vector2d gxy = (1 - t) * g0 + t * g1;
            n = Eigen::Vector3d(gxy.x(), gxy.y(), (s1 - s0) / dz);
          } else if (params.source == Source::mask) {
            // The region vanishes in one of the two slices: close it half-way, like MC.
            t = 0.5;
            n = Eigen::Vector3d(0, 0, f0 > 0 ? 1.0 : -1.0);
          } else {
            // Linear crossing of the field along the column; outward = -grad f (f > 0 inside).
            t = f0 / (f0 - f1);
            const double gx = (1 - t) * grad_component(f, g, i, j, k, 0) + t * grad_component(f, g, i, j, k + 1, 0);
            const double gy = (1 - t) * grad_component(f, g, i, j, k, 1) + t * grad_component(f, g, i, j, k + 1, 1);
            n = -Eigen::Vector3d(gx, gy, (f1 - f0) / dz);
          }
          const double len = n.norm();
          n = len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d(0, 0, f0 > 0 ? 1.0 : -1.0);
          // Position from the partial volume, normal from the shape; where the partial-volume
          // model does not hold, the linear crossing of the grey values along the column (as
          // marching cubes places it).
          if (std::isfinite(pv_z)) {
            t = (pv_z - z0) / dz;
            ++out.partial_volume_gaps;
          } else if (params.source == Source::grey && params.gap_height == ContourParams::GapHeight::partial_volume) {
            t = f0 / (f0 - f1);
          }
          out.points.emplace_back(q.x(), q.y(), z0 + t * dz);
          out.normals.push_back(n);
          out.source.push_back(PointSource::gap);
          if (thin) ++out.thin_gaps;
          out.slice.push_back(-1);
          out.local_contour.push_back(-1);
        }
    });
  }

  // Cap samples half a slice beyond the first and last slice (§4.3), like MC's closing.
  std::vector<SliceOutput> caps(2);
  if (params.cap_samples) {
    for (int side = 0; side < 2; ++side) {
      const int k = side == 0 ? 0 : g.nz - 1;
      const double step = g.nz >= 2 ? (side == 0 ? g.slice_z_mm[1] - g.slice_z_mm[0]
                                                 : g.slice_z_mm[static_cast<std::size_t>(k)] - g.slice_z_mm[static_cast<std::size_t>(k) - 1])
                                    : h;
      const double z = g.slice_z_mm[static_cast<std::size_t>(k)] + (side == 0 ? -0.5 : 0.5) * step;
      SliceOutput& out = caps[static_cast<std::size_t>(side)];
      for (int j = 0; j < g.ny; ++j)
        for (int i = 0; i < g.nx; ++i) {
          const double s = sd_at(k, i, j);
          if (s >= -h) continue;  // keep only pixels farther than h from the contour
          if (!keep_sparse(i, j, -s)) continue;
          out.points.emplace_back(i * g.spacing_x_mm, j * g.spacing_y_mm, z);
          out.normals.emplace_back(0, 0, side == 0 ? -1.0 : 1.0);
          out.source.push_back(PointSource::cap);
          out.slice.push_back(-1);
          out.local_contour.push_back(-1);
        }
      if (params.cap_rim_samples) {
        // The slice's contours continued straight up (or down) to the cap plane: the first /
        // last voxel layer reaches it, so the wall does too (rows at most h apart).
        const SliceOutput& sl = slices[static_cast<std::size_t>(k)];
        const double zk = g.slice_z_mm[static_cast<std::size_t>(k)];
        const int rows = std::max(1, static_cast<int>(std::ceil(std::abs(z - zk) / h - 1e-9)));
        for (std::size_t q = 0; q < sl.points.size(); ++q) {
          if (sl.source[q] != PointSource::contour) continue;
          for (int r = 1; r <= rows; ++r) {
            out.points.emplace_back(sl.points[q].x(), sl.points[q].y(), zk + (z - zk) * r / rows);
            out.normals.push_back(sl.normals[q]);
            out.source.push_back(PointSource::rim);
            out.slice.push_back(-1);
            out.local_contour.push_back(-1);
          }
        }
      }
    }
  }

  // Concatenate: caps(first), then per slice its contours followed by the gap samples above it.
  PointCloud& cloud = result.cloud;
  auto append = [&](const SliceOutput& s) {
    const std::size_t base = cloud.points.size();
    const int cbase = static_cast<int>(result.contours.size());
    for (Contour c : s.contours) {
      c.first += base;
      result.contours.push_back(c);
    }
    cloud.points.insert(cloud.points.end(), s.points.begin(), s.points.end());
    cloud.normals.insert(cloud.normals.end(), s.normals.begin(), s.normals.end());
    cloud.source.insert(cloud.source.end(), s.source.begin(), s.source.end());
    cloud.slice.insert(cloud.slice.end(), s.slice.begin(), s.slice.end());
    for (int lc : s.local_contour) result.contour_id.push_back(lc < 0 ? -1 : cbase + lc);
  };
  append(caps[0]);
  for (int k = 0; k < g.nz; ++k) {
    const SliceOutput& s = slices[static_cast<std::size_t>(k)];
    if (!s.contours.empty()) ++result.report.slices_with_contours;
    result.report.holes += s.holes;
    result.report.open_chains += s.open_chains;
    append(s);
    append(gaps[static_cast<std::size_t>(k)]);
    result.report.gap_points_partial_volume += gaps[static_cast<std::size_t>(k)].partial_volume_gaps;
    result.report.gap_points_thin += gaps[static_cast<std::size_t>(k)].thin_gaps;
  }
  append(caps[1]);
  for (PointSource s : cloud.source) {
    if (s == PointSource::contour) ++result.report.contour_points;
    else if (s == PointSource::gap) ++result.report.gap_points;
    else if (s == PointSource::rim) ++result.report.rim_points;
    else ++result.report.cap_points;
  }
  result.report.contours = result.contours.size();
  result.report.seconds = clock.seconds();
  return result;
}

}  // namespace ctmesh::pointcloud
