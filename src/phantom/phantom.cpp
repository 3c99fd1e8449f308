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

// One-dimensional separable Gaussian blur along `axis` with clamped (replicated) borders.
void blur_axis(std::vector<float>& v, const Grid& g, int axis, double sigma_vox) {
  const int radius = static_cast<int>(std::ceil(3.0 * sigma_vox));
  if (radius < 1) return;
  std::vector<double> w(static_cast<std::size_t>(2 * radius + 1));
  double sum = 0.0;
  for (int t = -radius; t <= radius; ++t) {
    w[static_cast<std::size_t>(t + radius)] = std::exp(-0.5 * (t / sigma_vox) * (t / sigma_vox));
    sum += w[static_cast<std::size_t>(t + radius)];
  }
  for (double& x : w) x /= sum;
  const int n[3] = {g.nx, g.ny, g.nz};
  const std::size_t stride[3] = {1, static_cast<std::size_t>(g.nx), static_cast<std::size_t>(g.nx) * g.ny};
  const int len = n[axis];
  // Lines along `axis` are indexed by the other two coordinates.
  const int a1 = axis == 0 ? 1 : 0, a2 = axis == 2 ? 1 : 2;
  const std::vector<float> src = v;
  tbb::parallel_for(tbb::blocked_range<int>(0, n[a2]), [&](const tbb::blocked_range<int>& r) {
    for (int c2 = r.begin(); c2 < r.end(); ++c2)
      for (int c1 = 0; c1 < n[a1]; ++c1) {
        const std::size_t base = c1 * stride[a1] + static_cast<std::size_t>(c2) * stride[a2];
        for (int t = 0; t < len; ++t) {
          double acc = 0.0;
          for (int o = -radius; o <= radius; ++o) {
            const int s = std::clamp(t + o, 0, len - 1);
            acc += w[static_cast<std::size_t>(o + radius)] * src[base + static_cast<std::size_t>(s) * stride[axis]];
          }
          v[base + static_cast<std::size_t>(t) * stride[axis]] = static_cast<float>(acc);
        }
      }
  });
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
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(params.rotate_deg * kPi / 180.0, axis).toRotationMatrix();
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
  // A voxel's footprint is the box of half sizes (sx/2, sy/2, thick/2) around its centre.
  // The field is 1-Lipschitz with |field| <= distance, so |field(centre)| >= half-diagonal
  // means the footprint is entirely inside or outside. Tiles of kTile x kTile voxels in one
  // slice are decided at once the same way, which keeps large grids fast.
  const double half_diag = 0.5 * std::sqrt(sx * sx + sy * sy + thick * thick);
  constexpr int kTile = 8;
  std::vector<std::size_t> inside_count(static_cast<std::size_t>(n[2]), 0), partial_count(static_cast<std::size_t>(n[2]), 0);
  std::vector<double> occupied(static_cast<std::size_t>(n[2]), 0.0);
  tbb::parallel_for(tbb::blocked_range<int>(0, n[2]), [&](const tbb::blocked_range<int>& range) {
    for (int k = range.begin(); k < range.end(); ++k) {
      std::size_t n_in = 0, n_part = 0;
      double occ = 0.0;
      for (int tj = 0; tj < n[1]; tj += kTile)
        for (int ti = 0; ti < n[0]; ti += kTile) {
          const int i1 = std::min(ti + kTile, n[0]), j1 = std::min(tj + kTile, n[1]);
          const Vec3 tile_centre = grid.to_lps(Vec3(0.5 * (ti + i1 - 1) * sx, 0.5 * (tj + j1 - 1) * sy, grid.slice_z_mm[static_cast<std::size_t>(k)]));
          const double tile_half_diag = 0.5 * std::sqrt(std::pow((i1 - ti) * sx, 2) + std::pow((j1 - tj) * sy, 2) + thick * thick);
          const double tf = shape.distance_bound_mm(tile_centre);
          if (std::abs(tf) > tile_half_diag * (1.0 + 1e-9)) {
            if (tf < 0.0) {
              for (int j = tj; j < j1; ++j)
                for (int i = ti; i < i1; ++i) vol.values[grid.index(i, j, k)] = 1.0f;
              const std::size_t cnt = static_cast<std::size_t>(i1 - ti) * static_cast<std::size_t>(j1 - tj);
              n_in += cnt;
              occ += static_cast<double>(cnt);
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
                if (f < 0.0) ++n_in;
              } else {
                // Midpoint rule on a ssx x ssy x ssz lattice of the footprint.
                int hits = 0;
                for (int c3 = 0; c3 < ssz; ++c3) {
                  const double dz = ((c3 + 0.5) / ssz - 0.5) * thick;
                  for (int c2 = 0; c2 < ssy; ++c2) {
                    const double dy = ((c2 + 0.5) / ssy - 0.5) * sy;
                    for (int c1 = 0; c1 < ssx; ++c1) {
                      const double dx = ((c1 + 0.5) / ssx - 0.5) * sx;
                      if (shape.inside(c + Vec3(dx, dy, dz))) ++hits;
                    }
                  }
                }
                frac = static_cast<double>(hits) / (static_cast<double>(ssx) * ssy * ssz);
                ++n_part;
              }
              occ += frac;
              vol.values[grid.index(i, j, k)] = static_cast<float>(frac);
            }
        }
      inside_count[static_cast<std::size_t>(k)] = n_in;
      partial_count[static_cast<std::size_t>(k)] = n_part;
      occupied[static_cast<std::size_t>(k)] = occ;
    }
  });
  double occ_total = 0.0;
  for (int k = 0; k < n[2]; ++k) {
    rep.voxels_inside += inside_count[static_cast<std::size_t>(k)];
    rep.voxels_partial += partial_count[static_cast<std::size_t>(k)];
    occ_total += occupied[static_cast<std::size_t>(k)];
  }
  // Each slice integrates over `thick`, but slices are `sz` apart: the occupied volume is
  // the fraction sum times sx * sy * sz (exact when thick == sz; a slab average otherwise).
  rep.occupied_volume_mm3 = occ_total * sx * sy * sz;
  rep.exact_volume_mm3 = shape.exact_volume_mm3();

  // Optional Gaussian PSF, per axis in voxel units of that axis.
  if (params.psf_sigma_mm > 0.0) {
    for (int a = 0; a < 3; ++a) blur_axis(vol.values, grid, a, params.psf_sigma_mm / spacing[a]);
  }

  // Fractions -> HU, then seeded noise.
  const double bone = params.bone_hu, tissue = params.tissue_hu;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, vol.values.size()), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t idx = r.begin(); idx < r.end(); ++idx)
      vol.values[idx] = static_cast<float>(tissue + (bone - tissue) * vol.values[idx]);
  });
  if (params.noise_hu > 0.0) {
    // One stream per slice, seeded from (seed, slice): reproducible bytes whatever the
    // thread count, and the slices are generated in parallel.
    const std::size_t slice_size = static_cast<std::size_t>(n[0]) * static_cast<std::size_t>(n[1]);
    tbb::parallel_for(tbb::blocked_range<int>(0, n[2]), [&](const tbb::blocked_range<int>& r) {
      for (int k = r.begin(); k < r.end(); ++k) {
        std::mt19937_64 rng(mix(mix(params.seed ^ 0x6E6F697365ull) + static_cast<std::uint64_t>(k)));  // "noise"
        std::normal_distribution<double> gauss(0.0, params.noise_hu);
        float* v = vol.values.data() + static_cast<std::size_t>(k) * slice_size;
        for (std::size_t idx = 0; idx < slice_size; ++idx) v[idx] = static_cast<float>(v[idx] + gauss(rng));
      }
    });
  }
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
          {"occupied_volume_mm3", r.occupied_volume_mm3},
          {"exact_volume_mm3", r.exact_volume_mm3},
          {"rotation_angle_deg", r.rotation_angle_deg},
          {"rotation_axis", r.rotation_axis},
          {"seconds", r.seconds}};
}

}  // namespace ctmesh::phantom
