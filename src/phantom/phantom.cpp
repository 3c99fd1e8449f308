// make_phantom(): partial-volume voxelisation, slice integration, PSF and noise.

#include "phantom/phantom.h"
#include "phantom/format.h"

#include "core/errors.h"
#include "core/timer.h"

#include <nlohmann/json.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>

namespace ctmesh::phantom {
namespace {

using detail::kPi;
using detail::num;
using Vec3 = Eigen::Vector3d;

void bad(const std::string& field, const std::string& why) {
  throw InvalidParameter("PhantomParams::" + field + " " + why);
}

// Independent seeded streams for the pose and the noise, so that changing the noise level
// never changes the pose (SplitMix64-style decorrelation of the user seed).
std::uint64_t mix(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// What the voxelisation of one slice found.
struct SliceOccupancy {
  std::size_t inside = 0;   // cells entirely in the solid
  std::size_t partial = 0;  // cells subsampled (the surface crosses their footprint)
  double occupied = 0.0;    // sum of the fractions
};

// Occupancy fractions of slice k of `grid` into out[0 .. nx * ny): each cell's footprint is the
// box of sizes `footprint` (mm, x y z) around its centre; where the surface may cross it, the
// midpoint rule on an ss[0] x ss[1] x ss[2] lattice of the footprint. The field is 1-Lipschitz
// with |field| <= distance, so |field(centre)| >= half-diagonal means the footprint is entirely
// inside or outside. Tiles of kTile x kTile cells are decided at once the same way, which keeps
// large grids fast.
SliceOccupancy occupancy_slice(const Shape& shape, const Grid& grid, int k, const Vec3& footprint,
                               const std::array<int, 3>& ss, float* out) {
  const double sx = grid.spacing_x_mm, sy = grid.spacing_y_mm;
  const double fx = footprint.x(), fy = footprint.y(), fz = footprint.z();
  const double half_diag = 0.5 * footprint.norm();
  constexpr int kTile = 8;
  SliceOccupancy r;
  for (int tj = 0; tj < grid.ny; tj += kTile)
    for (int ti = 0; ti < grid.nx; ti += kTile) {
      const int i1 = std::min(ti + kTile, grid.nx), j1 = std::min(tj + kTile, grid.ny);
      const Vec3 tile_centre = grid.to_lps(Vec3(0.5 * (ti + i1 - 1) * sx, 0.5 * (tj + j1 - 1) * sy, grid.slice_z_mm[static_cast<std::size_t>(k)]));
      const double tile_half_diag = 0.5 * std::sqrt(std::pow((i1 - ti - 1) * sx + fx, 2) + std::pow((j1 - tj - 1) * sy + fy, 2) + fz * fz);
      const double tf = shape.distance_bound_mm(tile_centre);
      if (std::abs(tf) > tile_half_diag * (1.0 + 1e-9)) {
        const float value = tf < 0.0 ? 1.0f : 0.0f;
        for (int j = tj; j < j1; ++j)
          for (int i = ti; i < i1; ++i) out[static_cast<std::size_t>(j) * grid.nx + i] = value;
        if (tf < 0.0) {
          const std::size_t cnt = static_cast<std::size_t>(i1 - ti) * static_cast<std::size_t>(j1 - tj);
          r.inside += cnt;
          r.occupied += static_cast<double>(cnt);
        }
        continue;
      }
      for (int j = tj; j < j1; ++j)
        for (int i = ti; i < i1; ++i) {
          const Vec3 c = grid.to_lps(grid.grid_mm(i, j, k));
          const double f = shape.distance_bound_mm(c);
          double frac;
          if (std::abs(f) > half_diag * (1.0 + 1e-9)) {
            frac = f < 0.0 ? 1.0 : 0.0;
            if (f < 0.0) ++r.inside;
          } else {
            int hits = 0;
            for (int c3 = 0; c3 < ss[2]; ++c3) {
              const double dz = ((c3 + 0.5) / ss[2] - 0.5) * fz;
              for (int c2 = 0; c2 < ss[1]; ++c2) {
                const double dy = ((c2 + 0.5) / ss[1] - 0.5) * fy;
                for (int c1 = 0; c1 < ss[0]; ++c1) {
                  const double dx = ((c1 + 0.5) / ss[0] - 0.5) * fx;
                  if (shape.inside(c + Vec3(dx, dy, dz))) ++hits;
                }
              }
            }
            frac = static_cast<double>(hits) / (static_cast<double>(ss[0]) * ss[1] * ss[2]);
            ++r.partial;
          }
          r.occupied += frac;
          out[static_cast<std::size_t>(j) * grid.nx + i] = static_cast<float>(frac);
        }
    }
  return r;
}

// Antiderivative of the standard normal CDF: Psi(x) = x Phi(x) + phi(x).
double normal_cdf_integral(double x) {
  return x * 0.5 * std::erfc(-x / std::sqrt(2.0)) + std::exp(-0.5 * x * x) / std::sqrt(2.0 * kPi);
}

// Weights of one axis's imaging kernel K = box(width) * Gaussian(sigma) (unit integral) over sub-
// cells of size h, m of them per voxel: weight[o] = the integral of K over the sub-cell o - R
// places from the voxel's first one, for o in [0, 2R + m). Exact (closed form of the integral).
std::vector<double> subcell_weights(double width_mm, double sigma_mm, double h_mm, int m, int& reach) {
  reach = static_cast<int>(std::ceil((0.5 * width_mm + 5.0 * sigma_mm) / h_mm)) + 1;
  // Integral of K from -inf to t: (sigma / width) [Psi((t + w/2) / sigma) - Psi((t - w/2) / sigma)].
  const auto cumulative = [&](double t) {
    return sigma_mm / width_mm *
           (normal_cdf_integral((t + 0.5 * width_mm) / sigma_mm) - normal_cdf_integral((t - 0.5 * width_mm) / sigma_mm));
  };
  std::vector<double> w(static_cast<std::size_t>(2 * reach + m));
  double sum = 0.0;
  for (int o = -reach; o < reach + m; ++o) {
    const double t = (o - 0.5 * (m - 1)) * h_mm;  // sub-cell centre relative to the voxel centre
    w[static_cast<std::size_t>(o + reach)] = cumulative(t + 0.5 * h_mm) - cumulative(t - 0.5 * h_mm);
    sum += w[static_cast<std::size_t>(o + reach)];
  }
  for (double& x : w) x /= sum;  // the tails beyond 5 sigma: ~1e-7
  return w;
}

// Sub-cells per voxel and axis at most: a PSF far below the spacing needs no finer sub-cells than
// the partial volume's own subsamples (each sub-cell's weight is the kernel's exact integral over
// it), and a fine slice stays at most 64 slices' size.
constexpr int kMaxSubcells = 8;

// The voxel values of an imaging with a Gaussian PSF, as fractions: each voxel is the solid's
// indicator integrated against its footprint's box convolved with the PSF, per axis
// K_a = box(w_a) * G(sigma), w = (pixel, pixel, slice thickness). The indicator is voxelised on
// sub-cells of at most sigma / 3 (m_a per voxel along axis a, at most kMaxSubcells) and every sub-cell weighted by the
// integral of K over it. (A discrete Gaussian on the voxels instead, as before, is a poor PSF
// where sigma is below the spacing: at 1 mm slices and sigma 0.5 mm a 3-tap filter of variance
// 0.21 mm^2 and a staircase profile.) One fine z layer at a time is voxelised and reduced in x
// and y at once, so memory is m_z times the volume's. Returns m.
std::array<int, 3> blurred_occupancy(const Shape& shape, const Grid& grid, double thick_mm, double sigma_mm,
                                     const std::array<int, 3>& ss, std::vector<float>& values, SliceOccupancy& total,
                                     std::size_t max_voxels) {
  const Vec3 s(grid.spacing_x_mm, grid.spacing_y_mm, grid.slice_z_mm.size() > 1 ? grid.slice_z_mm[1] - grid.slice_z_mm[0] : thick_mm);
  const int n[3] = {grid.nx, grid.ny, grid.nz};
  std::array<int, 3> m{}, fine_ss{}, reach{};
  Vec3 h;
  std::vector<double> w[3];
  const double width[3] = {s.x(), s.y(), thick_mm};
  for (int a = 0; a < 3; ++a) {
    m[static_cast<std::size_t>(a)] = std::clamp(static_cast<int>(std::ceil(s[a] / (sigma_mm / 3.0) - 1e-9)), 1, kMaxSubcells);
    h[a] = s[a] / m[static_cast<std::size_t>(a)];
    fine_ss[static_cast<std::size_t>(a)] = std::max(1, (ss[static_cast<std::size_t>(a)] + m[static_cast<std::size_t>(a)] - 1) / m[static_cast<std::size_t>(a)]);
    w[a] = subcell_weights(width[a], sigma_mm, h[a], m[static_cast<std::size_t>(a)], reach[static_cast<std::size_t>(a)]);
  }
  const int N[3] = {n[0] * m[0], n[1] * m[1], n[2] * m[2]};
  const double layered = static_cast<double>(n[0]) * n[1] * N[2];
  if (layered > static_cast<double>(max_voxels))
    bad("max_voxels", "exceeded: the PSF's sub-cell layers would hold " + num(layered) + " values (limit " +
                          std::to_string(max_voxels) + ")");
  Grid fine = Grid::uniform(N[0], N[1], N[2], h.x(), h.y(), h.z());
  fine.origin_lps_mm = grid.origin_lps_mm - 0.5 * s + 0.5 * h;
  // Reduces a line of fine values (stride fs, length N) to n coarse ones (stride cs).
  const auto reduce = [](const float* in, std::size_t fs, int len_fine, float* out, std::size_t cs, int len, int mm,
                         const std::vector<double>& wt, int r) {
    for (int i = 0; i < len; ++i) {
      double acc = 0.0;
      for (int o = -r; o < r + mm; ++o) {
        const int f = std::clamp(i * mm + o, 0, len_fine - 1);
        acc += wt[static_cast<std::size_t>(o + r)] * in[static_cast<std::size_t>(f) * fs];
      }
      out[static_cast<std::size_t>(i) * cs] = static_cast<float>(acc);
    }
  };
  const std::size_t coarse_slice = static_cast<std::size_t>(n[0]) * n[1];
  std::vector<float> layers(coarse_slice * N[2]);
  std::vector<SliceOccupancy> per_layer(static_cast<std::size_t>(N[2]));
  tbb::parallel_for(tbb::blocked_range<int>(0, N[2]), [&](const tbb::blocked_range<int>& range) {
    std::vector<float> sub(static_cast<std::size_t>(N[0]) * N[1]), half(static_cast<std::size_t>(n[0]) * N[1]);
    for (int kf = range.begin(); kf < range.end(); ++kf) {
      per_layer[static_cast<std::size_t>(kf)] = occupancy_slice(shape, fine, kf, h, fine_ss, sub.data());
      for (int j = 0; j < N[1]; ++j)
        reduce(sub.data() + static_cast<std::size_t>(j) * N[0], 1, N[0], half.data() + static_cast<std::size_t>(j) * n[0], 1, n[0], m[0], w[0], reach[0]);
      float* layer = layers.data() + static_cast<std::size_t>(kf) * coarse_slice;
      for (int i = 0; i < n[0]; ++i)
        reduce(half.data() + i, static_cast<std::size_t>(n[0]), N[1], layer + i, static_cast<std::size_t>(n[0]), n[1], m[1], w[1], reach[1]);
    }
  });
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, coarse_slice), [&](const tbb::blocked_range<std::size_t>& range) {
    for (std::size_t c = range.begin(); c < range.end(); ++c)
      reduce(layers.data() + c, coarse_slice, N[2], values.data() + c, coarse_slice, n[2], m[2], w[2], reach[2]);
  });
  const double cell = h.x() * h.y() * h.z();
  for (const SliceOccupancy& l : per_layer) {
    total.inside += l.inside;
    total.partial += l.partial;
    total.occupied += l.occupied * cell;
  }
  return m;
}

// Fractions -> HU, then seeded noise, in place.
void to_hounsfield_with_noise(const PhantomParams& params, Volume& vol) {
  const Grid& grid = vol.grid;
  const double bone = params.bone_hu, tissue = params.tissue_hu;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, vol.values.size()), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t idx = r.begin(); idx < r.end(); ++idx)
      vol.values[idx] = static_cast<float>(tissue + (bone - tissue) * vol.values[idx]);
  });
  if (params.noise_hu > 0.0) {
    // One stream per slice, seeded from (seed, slice): reproducible bytes whatever the
    // thread count, and the slices are generated in parallel.
    const std::size_t slice_size = static_cast<std::size_t>(grid.nx) * static_cast<std::size_t>(grid.ny);
    tbb::parallel_for(tbb::blocked_range<int>(0, grid.nz), [&](const tbb::blocked_range<int>& r) {
      for (int k = r.begin(); k < r.end(); ++k) {
        std::mt19937_64 rng(mix(mix(params.seed ^ 0x6E6F697365ull) + static_cast<std::uint64_t>(k)));  // "noise"
        std::normal_distribution<double> gauss(0.0, params.noise_hu);
        float* v = vol.values.data() + static_cast<std::size_t>(k) * slice_size;
        for (std::size_t idx = 0; idx < slice_size; ++idx) v[idx] = static_cast<float>(v[idx] + gauss(rng));
      }
    });
  }
}

}  // namespace

void PhantomParams::validate() const {
  for (int a = 0; a < 3; ++a)
    if (!(spacing_mm[static_cast<std::size_t>(a)] > 0.0) || !std::isfinite(spacing_mm[static_cast<std::size_t>(a)]))
      bad("spacing_mm", "must be > 0 on every axis (got " + num(spacing_mm[static_cast<std::size_t>(a)]) + ")");
  if (!(slice_thickness_mm >= 0.0) || !std::isfinite(slice_thickness_mm))
    bad("slice_thickness_mm", "must be >= 0 (got " + num(slice_thickness_mm) + ")");
  if (!(noise_hu >= 0.0) || !std::isfinite(noise_hu)) bad("noise_hu", "must be >= 0 (got " + num(noise_hu) + ")");
  if (!(psf_sigma_mm >= 0.0) || !std::isfinite(psf_sigma_mm))
    bad("psf_sigma_mm", "must be >= 0 (got " + num(psf_sigma_mm) + ")");
  if (!(rotate_deg >= 0.0 && rotate_deg <= 180.0)) bad("rotate_deg", "must be in [0, 180] (got " + num(rotate_deg) + ")");
  if (!std::isfinite(bone_hu) || !std::isfinite(tissue_hu) || bone_hu == tissue_hu)
    bad("bone_hu", "must be finite and differ from tissue_hu (got " + num(bone_hu) + " and " + num(tissue_hu) + ")");
  if (!(margin_mm >= 0.0) || !std::isfinite(margin_mm)) bad("margin_mm", "must be >= 0 (got " + num(margin_mm) + ")");
  if (supersample < 1 || supersample > 32) bad("supersample", "must be in [1, 32] (got " + std::to_string(supersample) + ")");
  const bool auto_dims = dims_vox[0] == 0 && dims_vox[1] == 0 && dims_vox[2] == 0;
  if (!auto_dims)
    for (int d : dims_vox)
      if (d < 1) bad("dims_vox", "must be all 0 (automatic) or all >= 1 (got " + std::to_string(d) + ")");
  if (!(tilt_deg < 0.0 || tilt_deg <= 180.0) || std::isnan(tilt_deg))
    bad("tilt_deg", "must be < 0 (random rotation) or in [0, 180] (got " + num(tilt_deg) + ")");
  if (!center_lps_mm.allFinite()) bad("center_lps_mm", "must be finite");
  if (max_voxels == 0) bad("max_voxels", "must be > 0");
  Shape::make(shape, dims);  // throws InvalidParameter naming the ShapeDims field
}

PhantomParams realistic_imaging(PhantomParams base) {
  base.psf_sigma_mm = 0.5;
  base.noise_hu = 60.0;
  base.spacing_mm[2] = 1.0;
  base.slice_thickness_mm = 0.0;
  return base;
}

Shape posed_shape(const PhantomParams& params) {
  params.validate();
  Shape shape = Shape::make(params.shape, params.dims);
  std::mt19937_64 rng(mix(params.seed));
  std::normal_distribution<double> gauss(0.0, 1.0);
  Vec3 axis;
  do {
    // One draw per statement: the three arguments of a constructor call are evaluated in an
    // unspecified order (GCC right to left, Clang left to right), which gave the two compilers
    // different phantoms. Drawn z, y, x: GCC's order, so every phantom (and every figure
    // measured on one) stays as it was.
    const double z = gauss(rng);
    const double y = gauss(rng);
    const double x = gauss(rng);
    axis = Vec3(x, y, z);
  } while (axis.norm() < 1e-6);
  axis.normalize();
  // The axis is drawn even for an explicit tilt, so the seed's stream is the same either way.
  const Eigen::Matrix3d rot =
      params.tilt_deg >= 0.0 ? Eigen::AngleAxisd(params.tilt_deg * kPi / 180.0, Vec3::UnitX()).toRotationMatrix()
                             : Eigen::AngleAxisd(params.rotate_deg * kPi / 180.0, axis).toRotationMatrix();
  shape.set_pose(rot, params.center_lps_mm);
  return shape;
}

PhantomResult make_phantom(const PhantomParams& params) {
  Stopwatch watch;
  params.validate();
  PhantomResult result;
  result.truth = posed_shape(params);
  const Shape& shape = result.truth;
  PhantomReport& rep = result.report;
  {
    const Eigen::AngleAxisd aa(shape.rotation());
    rep.rotation_angle_deg = aa.angle() * 180.0 / kPi;
    rep.rotation_axis = {aa.axis().x(), aa.axis().y(), aa.axis().z()};
  }

  const double sx = params.spacing_mm[0], sy = params.spacing_mm[1], sz = params.spacing_mm[2];
  const double thick = params.slice_thickness_mm > 0.0 ? params.slice_thickness_mm : sz;
  rep.slice_thickness_mm = thick;

  // Grid: posed bounding box + margin, centred on the box.
  const Eigen::AlignedBox3d box = shape.bounding_box_lps();
  const Vec3 centre = box.center();
  const Vec3 spacing(sx, sy, sz);
  int n[3];
  const bool auto_dims = params.dims_vox[0] == 0;
  for (int a = 0; a < 3; ++a) {
    if (auto_dims) {
      const double extent = box.sizes()[a] + 2.0 * params.margin_mm;
      n[a] = static_cast<int>(std::ceil(extent / spacing[a])) + 1;
    } else {
      n[a] = params.dims_vox[static_cast<std::size_t>(a)];
    }
  }
  const double voxels = static_cast<double>(n[0]) * n[1] * n[2];
  if (voxels > static_cast<double>(params.max_voxels))
    bad("max_voxels", "exceeded: the grid would have " + num(voxels) + " voxels (limit " +
                          std::to_string(params.max_voxels) + ")");
  Grid grid = Grid::uniform(n[0], n[1], n[2], sx, sy, sz);
  for (int a = 0; a < 3; ++a) grid.origin_lps_mm[a] = centre[a] - 0.5 * (n[a] - 1) * spacing[a];
  if (!auto_dims) {
    for (int a = 0; a < 3; ++a) {
      const double lo = grid.origin_lps_mm[a] - 0.5 * spacing[a];
      const double hi = grid.origin_lps_mm[a] + (n[a] - 0.5) * spacing[a];
      if (box.min()[a] < lo || box.max()[a] > hi)
        bad("dims_vox", "too small: the shape's bounding box (" + num(box.sizes()[a]) + " mm on axis " +
                            std::to_string(a) + ") does not fit in " + std::to_string(n[a]) + " voxels");
    }
  }
  rep.dims_vox = {n[0], n[1], n[2]};
  rep.voxels = grid.voxel_count();

  // Subsamples: `supersample` in x and y, and z enough to keep the sub-step near the in-plane one.
  const int ssx = params.supersample, ssy = params.supersample;
  const int ssz = std::max(1, static_cast<int>(std::lround(params.supersample * thick / std::min(sx, sy))));
  rep.subsamples = {ssx, ssy, ssz};

  Volume& vol = result.volume;
  vol.grid = grid;
  vol.unit = ValueUnit::hounsfield;
  vol.source = "";
  vol.values.assign(grid.voxel_count(), 0.0f);

  // Occupancy fractions first (double per voxel would double the memory; float is ample).
  SliceOccupancy total;
  if (params.psf_sigma_mm > 0.0) {
    rep.psf_subcells = blurred_occupancy(shape, grid, thick, params.psf_sigma_mm, {ssx, ssy, ssz}, vol.values, total,
                                         params.max_voxels);
    rep.occupied_volume_mm3 = total.occupied;
  } else {
    std::vector<SliceOccupancy> per_slice(static_cast<std::size_t>(n[2]));
    tbb::parallel_for(tbb::blocked_range<int>(0, n[2]), [&](const tbb::blocked_range<int>& range) {
      for (int k = range.begin(); k < range.end(); ++k)
        per_slice[static_cast<std::size_t>(k)] =
            occupancy_slice(shape, grid, k, Vec3(sx, sy, thick), {ssx, ssy, ssz}, vol.values.data() + grid.index(0, 0, k));
    });
    for (const SliceOccupancy& l : per_slice) {
      total.inside += l.inside;
      total.partial += l.partial;
      total.occupied += l.occupied;
    }
    // Each slice integrates over `thick`, but slices are `sz` apart: the occupied volume is
    // the fraction sum times sx * sy * sz (exact when thick == sz; a slab average otherwise).
    rep.occupied_volume_mm3 = total.occupied * sx * sy * sz;
  }
  rep.voxels_inside = total.inside;
  rep.voxels_partial = total.partial;
  rep.exact_volume_mm3 = shape.exact_volume_mm3();

  to_hounsfield_with_noise(params, vol);
  rep.seconds = watch.seconds();
  return result;
}

nlohmann::json truth_to_json(const Shape& shape, const PhantomParams& params) {
  nlohmann::json j;
  j["format"] = "ctmesh-phantom-truth";
  j["version"] = 1;
  j["truth"] = shape.to_json();
  j["frame"] = "LPS millimetres; the volume's grid has identity axes, so LPS = grid frame + origin";
  const double thick = params.slice_thickness_mm > 0.0 ? params.slice_thickness_mm : params.spacing_mm[2];
  j["imaging"] = {{"spacing_mm", params.spacing_mm},
                  {"slice_thickness_mm", thick},
                  {"psf_sigma_mm", params.psf_sigma_mm},
                  {"noise_hu", params.noise_hu},
                  {"bone_hu", params.bone_hu},
                  {"tissue_hu", params.tissue_hu},
                  {"supersample", params.supersample},
                  {"rotate_deg", params.rotate_deg},
                  {"seed", params.seed},
                  {"margin_mm", params.margin_mm}};
  if (params.tilt_deg >= 0.0) j["imaging"]["tilt_deg"] = params.tilt_deg;  // pose about LPS x, no random axis
  return j;
}

nlohmann::json truth_to_json(const PhantomResult& result, const PhantomParams& params) {
  nlohmann::json j = truth_to_json(result.truth, params);
  const Grid& g = result.volume.grid;
  j["grid"] = {{"dims_vox", {g.nx, g.ny, g.nz}},
               {"spacing_mm", params.spacing_mm},
               {"origin_lps_mm", {g.origin_lps_mm.x(), g.origin_lps_mm.y(), g.origin_lps_mm.z()}},
               {"axes", "identity"}};
  j["report"] = to_json(result.report);
  return j;
}

nlohmann::json to_json(const PhantomReport& r) {
  return {{"dims_vox", r.dims_vox},
          {"voxels", r.voxels},
          {"voxels_inside", r.voxels_inside},
          {"voxels_partial", r.voxels_partial},
          {"slice_thickness_mm", r.slice_thickness_mm},
          {"subsamples", r.subsamples},
          {"psf_subcells", r.psf_subcells},
          {"occupied_volume_mm3", r.occupied_volume_mm3},
          {"exact_volume_mm3", r.exact_volume_mm3},
          {"rotation_angle_deg", r.rotation_angle_deg},
          {"rotation_axis", r.rotation_axis},
          {"seconds", r.seconds}};
}

// ---- Many-part phantoms ----------------------------------------------------------------------

namespace {

// A uniform draw in [0, 1) from the top 53 bits (std::uniform_real_distribution's algorithm is
// the library's choice; this one is the same everywhere).
double unit_draw(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

// The shape of the parts at `scale` (the vertebra's; other solids keep their dimensions).
Shape part_shape(const PhantomParams& base, double scale) {
  ShapeDims dims = base.dims;
  if (base.shape == ShapeKind::vertebra) dims.scale = scale;
  return Shape::make(base.shape, dims);
}

// Box of a part's local box after `rotation` about the local origin (mm, scale 1 for a vertebra).
Eigen::AlignedBox3d rotated_box(const Eigen::AlignedBox3d& local, const Eigen::Matrix3d& rotation) {
  Eigen::AlignedBox3d box;
  for (int c = 0; c < 8; ++c) {
    const Vec3 corner((c & 1) ? local.max().x() : local.min().x(), (c & 2) ? local.max().y() : local.min().y(),
                      (c & 4) ? local.max().z() : local.min().z());
    box.extend(rotation * corner);
  }
  return box;
}

}  // namespace

void ManyPartsParams::validate() const {
  base.validate();
  const auto fail = [](const std::string& field, const std::string& why) {
    throw InvalidParameter("ManyPartsParams::" + field + " " + why);
  };
  if (parts < 1 || parts > 10000) fail("parts", "must be in [1, 10000] (got " + std::to_string(parts) + ")");
  if (!(scale >= 0.0) || !std::isfinite(scale)) fail("scale", "must be >= 0 (got " + num(scale) + ")");
  if (scale > 0.0 && base.shape != ShapeKind::vertebra)
    fail("scale", "applies to vertebra parts only (the other solids keep base.dims)");
  if (base.dims_vox[0] == 0) fail("base.dims_vox", "must be given (all >= 1): the parts are placed in a fixed grid");
  if (base.psf_sigma_mm != 0.0) fail("base.psf_sigma_mm", "must be 0: several parts are imaged without a PSF");
  // A voxel footprint (pixel x pixel x slice thickness) shorter than the gap on every axis keeps
  // each voxel's footprint off all but one part, which lets the parts be voxelised in parallel.
  const double thick = base.slice_thickness_mm > 0.0 ? base.slice_thickness_mm : base.spacing_mm[2];
  const double footprint = std::max({base.spacing_mm[0], base.spacing_mm[1], thick});
  if (!(gap_mm > footprint) || !std::isfinite(gap_mm))
    fail("gap_mm", "must exceed the voxel footprint's longest side, " + num(footprint) + " mm (got " + num(gap_mm) + ")");
}

ManyPartsResult make_many_part_phantom(const ManyPartsParams& mp) {
  Stopwatch watch;
  mp.validate();
  const PhantomParams& params = mp.base;
  ManyPartsResult result;
  ManyPartsReport& mrep = result.report;
  PhantomReport& rep = mrep.phantom;

  const double sx = params.spacing_mm[0], sy = params.spacing_mm[1], sz = params.spacing_mm[2];
  const double thick = params.slice_thickness_mm > 0.0 ? params.slice_thickness_mm : sz;
  rep.slice_thickness_mm = thick;
  const int n[3] = {params.dims_vox[0], params.dims_vox[1], params.dims_vox[2]};
  const Vec3 spacing(sx, sy, sz);
  const double voxels = static_cast<double>(n[0]) * n[1] * n[2];
  if (voxels > static_cast<double>(params.max_voxels))
    bad("max_voxels", "exceeded: the grid would have " + num(voxels) + " voxels (limit " +
                          std::to_string(params.max_voxels) + ")");
  Grid grid = Grid::uniform(n[0], n[1], n[2], sx, sy, sz);
  for (int a = 0; a < 3; ++a) grid.origin_lps_mm[a] = params.center_lps_mm[a] - 0.5 * (n[a] - 1) * spacing[a];
  rep.dims_vox = {n[0], n[1], n[2]};
  rep.voxels = grid.voxel_count();
  // The region the parts may occupy: the voxel centres' box less the margin.
  Vec3 lo, extent;
  for (int a = 0; a < 3; ++a) {
    lo[a] = grid.origin_lps_mm[a] + params.margin_mm;
    extent[a] = (n[a] - 1) * spacing[a] - 2.0 * params.margin_mm;
    if (!(extent[a] > mp.gap_mm))
      bad("dims_vox", "too small: " + std::to_string(n[a]) + " voxels on axis " + std::to_string(a) +
                          " leave no room inside the margin");
  }

  // One seeded stream for the poses and the cells, independent of the noise's.
  std::mt19937_64 rng(mix(params.seed ^ 0x7061727473ull));  // "parts"
  std::normal_distribution<double> gauss(0.0, 1.0);
  const double angle_rad = params.rotate_deg * kPi / 180.0;
  const Eigen::AlignedBox3d unit_local = part_shape(params, 1.0).bounding_box_local();
  std::vector<Eigen::Matrix3d> rotations(static_cast<std::size_t>(mp.parts));
  std::vector<Eigen::AlignedBox3d> unit_boxes(static_cast<std::size_t>(mp.parts));
  for (std::size_t p = 0; p < rotations.size(); ++p) {
    Vec3 axis;
    do {
      const double x = gauss(rng);  // one draw per statement: a fixed order on every compiler
      const double y = gauss(rng);
      const double z = gauss(rng);
      axis = Vec3(x, y, z);
    } while (axis.norm() < 1e-6);
    rotations[p] = Eigen::AngleAxisd(angle_rad, axis.normalized()).toRotationMatrix();
    unit_boxes[p] = rotated_box(unit_local, rotations[p]);
  }

  // The lattice that allows the largest parts: scale_fit = min over parts and axes of
  // (cell - gap) / (part's rotated box at scale 1); the fewest cells among equals.
  const auto fit_scale = [&](const std::array<int, 3>& c) {
    double s = std::numeric_limits<double>::infinity();
    for (const Eigen::AlignedBox3d& b : unit_boxes)
      for (int a = 0; a < 3; ++a) s = std::min(s, (extent[a] / c[static_cast<std::size_t>(a)] - mp.gap_mm) / b.sizes()[a]);
    return s;
  };
  std::array<int, 3> lattice{1, 1, mp.parts};
  double best_fit = -1.0;
  for (int cx = 1; cx <= mp.parts; ++cx)
    for (int cy = 1; cx * cy <= mp.parts * 2; ++cy) {
      const int cz = (mp.parts + cx * cy - 1) / (cx * cy);
      const std::array<int, 3> c{cx, cy, cz};
      const double f = fit_scale(c);
      const long long cells = static_cast<long long>(cx) * cy * cz;
      const long long best_cells = static_cast<long long>(lattice[0]) * lattice[1] * lattice[2];
      if (f > best_fit * (1.0 + 1e-12) || (f >= best_fit * (1.0 - 1e-12) && cells < best_cells)) {
        best_fit = f;
        lattice = c;
      }
    }
  const bool scalable = params.shape == ShapeKind::vertebra;
  const double scale = mp.scale > 0.0 ? mp.scale : (scalable ? best_fit : 1.0);
  if (!(best_fit >= scale))
    bad("dims_vox", "too small for " + std::to_string(mp.parts) + " parts" +
                        (scalable ? " of scale " + num(scale) + " (at most " + num(best_fit) + " fits)" : ""));
  mrep.lattice = lattice;
  mrep.scale = scale;
  for (int a = 0; a < 3; ++a) mrep.cell_mm[static_cast<std::size_t>(a)] = extent[a] / lattice[static_cast<std::size_t>(a)];

  // Cells for the parts: a seeded Fisher-Yates shuffle (std::shuffle's is the library's choice).
  const int cells = lattice[0] * lattice[1] * lattice[2];
  std::vector<int> order(static_cast<std::size_t>(cells));
  for (int c = 0; c < cells; ++c) order[static_cast<std::size_t>(c)] = c;
  for (int c = cells - 1; c > 0; --c)
    std::swap(order[static_cast<std::size_t>(c)], order[static_cast<std::size_t>(rng() % static_cast<std::uint64_t>(c + 1))]);

  const Shape prototype = part_shape(params, scale);
  result.parts.reserve(static_cast<std::size_t>(mp.parts));
  for (std::size_t p = 0; p < static_cast<std::size_t>(mp.parts); ++p) {
    const int c = order[p];
    const int ci[3] = {c % lattice[0], (c / lattice[0]) % lattice[1], c / (lattice[0] * lattice[1])};
    Vec3 translation;
    for (int a = 0; a < 3; ++a) {
      const double cell = mrep.cell_mm[static_cast<std::size_t>(a)];
      const double size = scale * unit_boxes[p].sizes()[a];
      const double slack = std::max(0.0, cell - mp.gap_mm - size);
      const double box_min = lo[a] + ci[a] * cell + 0.5 * mp.gap_mm + unit_draw(rng) * slack;
      translation[a] = box_min - scale * unit_boxes[p].min()[a];
    }
    Shape part = prototype;
    part.set_pose(rotations[p], translation);
    result.parts.push_back(part);
  }

  Volume& vol = result.volume;
  vol.grid = grid;
  vol.unit = ValueUnit::hounsfield;
  vol.source = "";
  vol.values.assign(grid.voxel_count(), 0.0f);
  const int ssx = params.supersample, ssy = params.supersample;
  const int ssz = std::max(1, static_cast<int>(std::lround(params.supersample * thick / std::min(sx, sy))));
  rep.subsamples = {ssx, ssy, ssz};
  const Vec3 footprint(sx, sy, thick);

  // Each part on the voxels whose footprint meets its box; those voxel boxes are disjoint (the
  // gap exceeds the footprint), so the parts write disjoint voxels in parallel.
  std::vector<SliceOccupancy> per_part(result.parts.size());
  tbb::parallel_for(std::size_t{0}, result.parts.size(), [&](std::size_t p) {
    const Shape& part = result.parts[p];
    const Eigen::AlignedBox3d box = part.bounding_box_lps();
    int i0[3], i1[3];
    for (int a = 0; a < 3; ++a) {
      i0[a] = std::max(0, static_cast<int>(std::ceil((box.min()[a] - 0.5 * footprint[a] - grid.origin_lps_mm[a]) / spacing[a])));
      i1[a] = std::min(n[a] - 1, static_cast<int>(std::floor((box.max()[a] + 0.5 * footprint[a] - grid.origin_lps_mm[a]) / spacing[a])));
    }
    if (i1[0] < i0[0] || i1[1] < i0[1] || i1[2] < i0[2]) return;
    const int m[3] = {i1[0] - i0[0] + 1, i1[1] - i0[1] + 1, i1[2] - i0[2] + 1};
    Grid sub = Grid::uniform(m[0], m[1], m[2], sx, sy, sz);
    sub.origin_lps_mm = grid.origin_lps_mm + Vec3(i0[0] * sx, i0[1] * sy, i0[2] * sz);
    std::vector<SliceOccupancy> per_slice(static_cast<std::size_t>(m[2]));
    tbb::parallel_for(0, m[2], [&](int k) {
      std::vector<float> layer(static_cast<std::size_t>(m[0]) * m[1]);
      per_slice[static_cast<std::size_t>(k)] = occupancy_slice(part, sub, k, footprint, {ssx, ssy, ssz}, layer.data());
      for (int j = 0; j < m[1]; ++j)
        std::copy_n(layer.data() + static_cast<std::size_t>(j) * m[0], m[0], vol.values.data() + grid.index(i0[0], i0[1] + j, i0[2] + k));
    });
    for (const SliceOccupancy& l : per_slice) {
      per_part[p].inside += l.inside;
      per_part[p].partial += l.partial;
      per_part[p].occupied += l.occupied;
    }
  });
  for (std::size_t p = 0; p < per_part.size(); ++p) {
    rep.voxels_inside += per_part[p].inside;
    rep.voxels_partial += per_part[p].partial;
    rep.occupied_volume_mm3 += per_part[p].occupied * sx * sy * sz;  // as make_phantom(): a slab average when thick != sz
    rep.exact_volume_mm3 += result.parts[p].exact_volume_mm3();
  }
  to_hounsfield_with_noise(params, vol);
  rep.seconds = watch.seconds();
  return result;
}

nlohmann::json to_json(const ManyPartsReport& r) {
  nlohmann::json j = to_json(r.phantom);
  j["lattice"] = r.lattice;
  j["cell_mm"] = r.cell_mm;
  j["scale"] = r.scale;
  return j;
}

nlohmann::json truth_to_json(const ManyPartsResult& result, const ManyPartsParams& params) {
  nlohmann::json j = truth_to_json(result.parts.front(), params.base);
  j.erase("truth");
  nlohmann::json parts = nlohmann::json::array();
  double volume = 0.0, area = 0.0;
  int genus = 0;
  for (const Shape& s : result.parts) {
    parts.push_back(s.to_json());
    volume += s.exact_volume_mm3();
    area += s.exact_area_mm2();
    genus += s.genus();
  }
  j["parts"] = parts;
  j["components"] = result.parts.size();
  j["exact_volume_mm3"] = volume;
  j["exact_area_mm2"] = area;
  j["genus"] = genus;
  j["gap_mm"] = params.gap_mm;
  const Grid& g = result.volume.grid;
  j["grid"] = {{"dims_vox", {g.nx, g.ny, g.nz}},
               {"spacing_mm", params.base.spacing_mm},
               {"origin_lps_mm", {g.origin_lps_mm.x(), g.origin_lps_mm.y(), g.origin_lps_mm.z()}},
               {"axes", "identity"}};
  j["report"] = to_json(result.report);
  return j;
}

std::vector<Shape> parts_from_json(const nlohmann::json& j) {
  if (!j.contains("parts") || !j.at("parts").is_array() || j.at("parts").empty())
    throw InvalidInput("phantom truth: no \"parts\" array (not a many-part phantom)");
  std::vector<Shape> parts;
  for (const nlohmann::json& p : j.at("parts")) parts.push_back(Shape::from_json(p));
  return parts;
}

}  // namespace ctmesh::phantom
