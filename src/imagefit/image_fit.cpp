// fit_to_image(): the surface fitted to the grey values through the imaging model (stage H0).
#include "imagefit/image_fit.h"

#include "check/measures.h"
#include "check/topology.h"
#include "core/errors.h"
#include "core/timer.h"
#include "pointcloud/knn.h"

#include <nlohmann/json.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace ctmesh::imagefit {

void ImageFitParams::validate() const {
  auto bad = [](const std::string& f, double v, const char* rule) {
    throw InvalidParameter("ImageFitParams." + f + " = " + std::to_string(v) + ": must be " + rule);
  };
  if (!(std::isfinite(sigma_mm) && sigma_mm >= 0)) bad("sigma_mm", sigma_mm, "finite and >= 0");
  if (!std::isfinite(sigma_axial_mm)) bad("sigma_axial_mm", sigma_axial_mm, "finite (< 0: as sigma_mm)");
  if (iterations < 1) bad("iterations", iterations, ">= 1");
  if (solver_iterations < 1) bad("solver_iterations", solver_iterations, ">= 1");
  if (!(std::isfinite(smoothness) && smoothness >= 0)) bad("smoothness", smoothness, "finite and >= 0");
  if (!(std::isfinite(damping) && damping >= 0)) bad("damping", damping, "finite and >= 0");
  if (!(std::isfinite(irregular_weight) && irregular_weight > 0 && irregular_weight <= 1))
    bad("irregular_weight", irregular_weight, "in (0, 1]");
  if (!(std::isfinite(regular_edge_tolerance) && regular_edge_tolerance > 0))
    bad("regular_edge_tolerance", regular_edge_tolerance, "finite and > 0");
  if (roughness_passes < 0) bad("roughness_passes", roughness_passes, ">= 0");
  if (!(std::isfinite(max_shift_mm) && max_shift_mm > 0)) bad("max_shift_mm", max_shift_mm, "finite and > 0");
  if (!(min_radius_ratio >= 0 && min_radius_ratio < 1)) bad("min_radius_ratio", min_radius_ratio, "in [0, 1)");
  if (!(relax_passes >= 0 && relax_passes <= 100)) bad("relax_passes", relax_passes, "in [0, 100]");
  if (!(std::isfinite(band_sigmas) && band_sigmas > 0)) bad("band_sigmas", band_sigmas, "finite and > 0");
  if (!(std::isfinite(fine_step_mm) && fine_step_mm >= 0)) bad("fine_step_mm", fine_step_mm, "finite and >= 0");
  if (max_fine_cells == 0) bad("max_fine_cells", 0, "> 0");
  if (std::isinf(tissue_level)) bad("tissue_level", tissue_level, "finite or NaN (fitted)");
  if (std::isinf(bone_level)) bad("bone_level", bone_level, "finite or NaN (fitted)");
  if (std::isnan(tissue_level) != std::isnan(bone_level)) bad("bone_level", bone_level, "given together with tissue_level");
  if (std::isinf(foreign_above)) bad("foreign_above", foreign_above, "finite or NaN (none)");
  if (!(std::isfinite(region_mm) && region_mm > 0)) bad("region_mm", region_mm, "finite and > 0");
  if (min_region_voxels < 1) bad("min_region_voxels", 0, ">= 1");
  if (!(max_level_spread > 0 && max_level_spread <= 1)) bad("max_level_spread", max_level_spread, "in (0, 1]");
  if (!(std::isfinite(max_noise_ratio) && max_noise_ratio >= 1)) bad("max_noise_ratio", max_noise_ratio, "finite and >= 1");
  if (!(max_level_offset > 0 && max_level_offset <= 1)) bad("max_level_offset", max_level_offset, "in (0, 1]");
  if (!(std::isfinite(max_volume_change) && max_volume_change > 0)) bad("max_volume_change", max_volume_change, "finite and > 0");
}

nlohmann::json to_json(const ImageFitReport& r) {
  nlohmann::json j = {{"run", r.run},
                      {"sigma_mm", r.sigma_mm},
                      {"sigma_axial_mm", r.sigma_axial_mm},
                      {"fine_step_mm", r.fine_step_mm},
                      {"fine_cells", r.fine_cells},
                      {"shells", r.shells},
                      {"band_voxels", r.band_voxels},
                      {"excluded_voxels", r.excluded_voxels},
                      {"jacobian_entries", r.jacobian_entries},
                      {"iterations", r.iterations},
                      {"smoothness_used", r.smoothness_used},
                      {"levels_fitted", r.levels_fitted},
                      {"tissue_level", r.tissue_level},
                      {"bone_contrast", r.bone_contrast},
                      {"rms_residual_before", r.rms_residual_before},
                      {"rms_residual_after", r.rms_residual_after},
                      {"mean_shift_mm", r.mean_shift_mm},
                      {"mean_abs_shift_mm", r.mean_abs_shift_mm},
                      {"max_abs_shift_mm", r.max_abs_shift_mm},
                      {"shifts_clamped", r.shifts_clamped},
                      {"vertices_held", r.vertices_held},
                      {"vertices_relaxed", r.vertices_relaxed},
                      {"volume_change_mm3", r.volume_change_mm3},
                      {"regions_judged", r.regions.size()},
                      {"regions_fitted", r.regions_fitted},
                      {"vertices_free", r.vertices_free},
                      {"refused", r.refused},
                      {"why", r.why},
                      {"seconds", r.seconds}};
  if (!r.skipped_because.empty()) j["skipped_because"] = r.skipped_because;
  nlohmann::json regions = nlohmann::json::array();
  for (const ImageFitRegion& g : r.regions) {
    nlohmann::json e = {{"centre_mm", {g.centre_mm[0], g.centre_mm[1], g.centre_mm[2]}},
                        {"voxels", g.voxels},
                        {"tissue_level", g.tissue_level},
                        {"bone_contrast", g.bone_contrast},
                        {"tissue_spread", g.tissue_spread},
                        {"bone_spread", g.bone_spread},
                        {"residual", g.residual},
                        {"noise", g.noise},
                        {"fitted", g.fitted},
                        {"vertices", g.vertices},
                        {"mean_shift_mm", g.mean_shift_mm}};
    if (!g.fitted) e["refused_because"] = g.refused_because;
    regions.push_back(std::move(e));
  }
  j["regions"] = std::move(regions);
  return j;
}

namespace {

using Eigen::Vector3d;

// The relative noise (noise / contrast) at which ImageFitParams::smoothness applies as given:
// that of the realistic phantoms (60 HU over 1160 HU) it was tuned on.
constexpr double kReferenceNoise = 0.05;

// The solid's occupancy on a fine uniform grid; cell (i, j, k) spans origin + [i, i+1) h etc.
struct FineGrid {
  Vector3d origin = Vector3d::Zero();
  double h = 1;
  int n[3] = {0, 0, 0};
  std::vector<float> v;
  std::size_t index(int i, int j, int k) const {
    return static_cast<std::size_t>(i) + static_cast<std::size_t>(n[0]) * (static_cast<std::size_t>(j) + static_cast<std::size_t>(n[1]) * static_cast<std::size_t>(k));
  }
  // Trilinear value at a point (cell centres at origin + (i + ½) h); 0 outside.
  double sample(const Vector3d& q) const {
    const Vector3d f = (q - origin) / h - Vector3d::Constant(0.5);
    if (f.x() <= -1 || f.y() <= -1 || f.z() <= -1 || f.x() >= n[0] || f.y() >= n[1] || f.z() >= n[2]) return 0;
    const int i0 = static_cast<int>(std::floor(f.x())), j0 = static_cast<int>(std::floor(f.y())),
              k0 = static_cast<int>(std::floor(f.z()));
    const double ti = f.x() - i0, tj = f.y() - j0, tk = f.z() - k0;
    double s = 0;
    for (int c = 0; c < 8; ++c) {
      const int i = i0 + (c & 1), j = j0 + ((c >> 1) & 1), k = k0 + ((c >> 2) & 1);
      if (i < 0 || j < 0 || k < 0 || i >= n[0] || j >= n[1] || k >= n[2]) continue;
      const double w = ((c & 1) ? ti : 1 - ti) * (((c >> 1) & 1) ? tj : 1 - tj) * (((c >> 2) & 1) ? tk : 1 - tk);
      s += w * v[index(i, j, k)];
    }
    return s;
  }
};

// Occupancy of the solid bounded by closed, outward triangles: along every z column through a
// cell centre (i + ½, j + ½), the winding number from the signed crossings, integrated exactly
// over each cell's z extent. A point on an edge shared by two triangles is claimed by exactly
// one of them (the edge's sign is evaluated in its vertices' index order).
void voxelise(const std::vector<Vector3d>& pos, const std::vector<std::array<int, 3>>& tris, FineGrid& fg) {
  const int nx = fg.n[0], ny = fg.n[1], nz = fg.n[2];
  std::fill(fg.v.begin(), fg.v.end(), 0.0f);
  // Column positions carry a tiny irrational offset so that they meet vertices with probability 0.
  const double ox = fg.origin.x() + 0.5 * fg.h + 1.3e-7 * fg.h, oy = fg.origin.y() + 0.5 * fg.h + 0.7e-7 * fg.h;
  std::vector<std::vector<int>> rows(static_cast<std::size_t>(ny));
  for (std::size_t t = 0; t < tris.size(); ++t) {
    const auto& f = tris[t];
    const double y0 = std::min({pos[f[0]].y(), pos[f[1]].y(), pos[f[2]].y()});
    const double y1 = std::max({pos[f[0]].y(), pos[f[1]].y(), pos[f[2]].y()});
    const int j0 = std::max(0, static_cast<int>(std::ceil((y0 - oy) / fg.h)));
    const int j1 = std::min(ny - 1, static_cast<int>(std::floor((y1 - oy) / fg.h)));
    for (int j = j0; j <= j1; ++j) rows[static_cast<std::size_t>(j)].push_back(static_cast<int>(t));
  }
  tbb::parallel_for(tbb::blocked_range<int>(0, ny, 4), [&](const tbb::blocked_range<int>& range) {
    std::vector<std::vector<std::pair<double, int>>> cols(static_cast<std::size_t>(nx));
    for (int j = range.begin(); j != range.end(); ++j) {
      for (auto& c : cols) c.clear();
      const double y = oy + j * fg.h;
      for (int t : rows[static_cast<std::size_t>(j)]) {
        const auto& f = tris[static_cast<std::size_t>(t)];
        const Vector3d& a = pos[f[0]];
        const Vector3d& b = pos[f[1]];
        const Vector3d& c = pos[f[2]];
        const double area2 = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
        if (area2 == 0) continue;
        const int sign = area2 > 0 ? -1 : +1;  // outward normal up: leaving the solid going up
        const double x0 = std::min({a.x(), b.x(), c.x()}), x1 = std::max({a.x(), b.x(), c.x()});
        const int i0 = std::max(0, static_cast<int>(std::ceil((x0 - ox) / fg.h)));
        const int i1 = std::min(nx - 1, static_cast<int>(std::floor((x1 - ox) / fg.h)));
        for (int i = i0; i <= i1; ++i) {
          const double x = ox + i * fg.h;
          double w[3];
          bool in = true;
          for (int e = 0; e < 3 && in; ++e) {
            const int u = f[e], v = f[(e + 1) % 3];
            const int lo = std::min(u, v), hi = std::max(u, v);
            const Vector3d& p = pos[lo];
            const Vector3d& q = pos[hi];
            const double s = (q.x() - p.x()) * (y - p.y()) - (q.y() - p.y()) * (x - p.x());
            const bool forward = u == lo;
            const double val = forward ? s : -s;
            // Inside a counter-clockwise (in xy) triangle: every edge value > 0; clockwise: < 0.
            const double oriented = area2 > 0 ? val : -val;
            in = oriented > 0 || (oriented == 0 && forward == (area2 > 0));
            w[(e + 2) % 3] = val;  // barycentric weight of the opposite vertex (unnormalised)
          }
          if (!in) continue;
          const double z = (w[0] * a.z() + w[1] * b.z() + w[2] * c.z()) / (w[0] + w[1] + w[2]);
          cols[static_cast<std::size_t>(i)].emplace_back(z, sign);
        }
      }
      for (int i = 0; i < nx; ++i) {
        auto& c = cols[static_cast<std::size_t>(i)];
        if (c.empty()) continue;
        std::sort(c.begin(), c.end());
        int winding = 0;
        for (std::size_t s = 0; s + 1 < c.size(); ++s) {
          winding += c[s].second;
          if (winding == 0) continue;
          // Inside where the winding is positive; a shell around a cavity (wound inwards)
          // counts −1 there, so that the shells' occupancies add up.
          const float sign = winding > 0 ? 1.0f : -1.0f;
          // Inside between c[s] and c[s + 1]: add the overlap to every cell it touches.
          const double za = (c[s].first - fg.origin.z()) / fg.h, zb = (c[s + 1].first - fg.origin.z()) / fg.h;
          const int ka = std::max(0, static_cast<int>(std::floor(za))), kb = std::min(nz - 1, static_cast<int>(std::floor(zb)));
          for (int k = ka; k <= kb; ++k) {
            const double lo = std::max(za, static_cast<double>(k)), hi = std::min(zb, static_cast<double>(k + 1));
            if (hi > lo) fg.v[fg.index(i, j, k)] += sign * static_cast<float>(hi - lo);
          }
        }
      }
    }
  });
}

// Separable Gaussian blur of the fine grid, per axis (zero outside: the solid lies inside).
void blur(FineGrid& fg, const double sigma_cells[3]) {
  std::vector<float> tmp(fg.v.size());
  for (int axis = 0; axis < 3; ++axis) {
    const int r = std::max(1, static_cast<int>(std::ceil(3.5 * sigma_cells[axis])));
    std::vector<double> kern(static_cast<std::size_t>(2 * r + 1));
    double sum = 0;
    for (int d = -r; d <= r; ++d) sum += kern[static_cast<std::size_t>(d + r)] = std::exp(-0.5 * d * d / (sigma_cells[axis] * sigma_cells[axis]));
    for (double& k : kern) k /= sum;
    const int n = fg.n[axis];
    const std::size_t stride = axis == 0 ? 1 : axis == 1 ? static_cast<std::size_t>(fg.n[0]) : static_cast<std::size_t>(fg.n[0]) * fg.n[1];
    const int a1 = axis == 0 ? 1 : 0, a2 = axis == 2 ? 1 : 2;  // the two other axes
    const int m1 = fg.n[a1], m2 = fg.n[a2];
    tbb::parallel_for(tbb::blocked_range<int>(0, m2), [&](const tbb::blocked_range<int>& range) {
      std::vector<double> line(static_cast<std::size_t>(n));
      for (int q = range.begin(); q != range.end(); ++q)
        for (int p = 0; p < m1; ++p) {
          int c[3] = {0, 0, 0};
          c[a1] = p;
          c[a2] = q;
          const std::size_t base = fg.index(c[0], c[1], c[2]);
          bool any = false;
          for (int t = 0; t < n; ++t) any |= (line[static_cast<std::size_t>(t)] = fg.v[base + t * stride]) != 0;
          if (!any) {
            for (int t = 0; t < n; ++t) tmp[base + t * stride] = 0;
            continue;
          }
          for (int t = 0; t < n; ++t) {
            double s = 0;
            const int lo = std::max(0, t - r), hi = std::min(n - 1, t + r);
            for (int u = lo; u <= hi; ++u) s += kern[static_cast<std::size_t>(u - t + r)] * line[static_cast<std::size_t>(u)];
            tmp[base + t * stride] = static_cast<float>(s);
          }
        }
    });
    fg.v.swap(tmp);
  }
}

struct Band {
  std::vector<Vector3d> centre;          // grid-frame mm
  std::vector<double> value;             // grey value
  std::vector<std::array<int, 3>> voxel;  // (i, j, k)
};

// Vertex normals (area-weighted) and areas (a third of the incident faces').
void normals_and_areas(const std::vector<Vector3d>& pos, const std::vector<std::array<int, 3>>& tris,
                       std::vector<Vector3d>& normal, std::vector<double>& area) {
  normal.assign(pos.size(), Vector3d::Zero());
  area.assign(pos.size(), 0.0);
  for (const auto& f : tris) {
    const Vector3d c = (pos[f[1]] - pos[f[0]]).cross(pos[f[2]] - pos[f[0]]);
    for (int v : f) {
      normal[static_cast<std::size_t>(v)] += c;
      area[static_cast<std::size_t>(v)] += c.norm() / 6.0;
    }
  }
  for (auto& n : normal) {
    const double l = n.norm();
    n = l > 0 ? Vector3d(n / l) : Vector3d::Zero();
  }
}

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

}  // namespace

ImageFitResult fit_to_image(const TriangleMesh& mesh, const Volume& volume, const ImageFitParams& params, const Mask* mask) {
  params.validate();
  Stopwatch clock;
  ImageFitResult res;
  res.mesh = mesh;
  ImageFitReport& rep = res.report;
  if (params.sigma_mm <= 0) return res;
  const Grid& g = volume.grid;
  const double sxy = params.sigma_mm, sz = params.sigma_axial_mm < 0 ? params.sigma_mm : params.sigma_axial_mm;
  rep.sigma_mm = sxy;
  rep.sigma_axial_mm = sz;
  auto skip = [&](std::string why) {
    rep.skipped_because = std::move(why);
    rep.seconds = clock.seconds();
    return res;
  };
  if (mesh.triangles.empty()) return skip("empty mesh");
  if (g.nz < 2) return skip("a single slice");
  if (sz <= 0) return skip("no axial blur");
  {  // The winding number needs a closed mesh: every edge in exactly two triangles.
    const check::TopologyReport topo = check::topology(mesh);
    if (!topo.closed() || topo.non_manifold_edges.count != 0) return skip("the mesh is not closed and manifold");
  }

  std::vector<Vector3d> start = mesh.vertices;  // moved only tangentially (relax_shape)
  const auto& tris = mesh.triangles;
  const std::size_t nv = start.size();
  std::vector<Vector3d> dir;
  std::vector<double> area;
  normals_and_areas(start, tris, dir, area);

  // The mesh's box (for the band), and the fine grids' margin around each shell: the band and
  // the blur's reach, with max_shift_mm of room.
  Vector3d lo = start[0], hi = start[0];
  for (const Vector3d& p : start) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const double smax = std::max(sxy, sz);
  const double margin = params.max_shift_mm + (params.band_sigmas + 4.0) * smax;
  // One fine grid per shell: the blur is linear and the shells' solids are disjoint (or
  // cavities, counted negative), so the blurred solid is the sum of the shells'. On a scan of
  // many bones that is a fraction of one grid over their common box.
  struct Shell {
    std::vector<std::array<int, 3>> tris;
    Vector3d lo, hi;
    FineGrid grid;
  };
  std::vector<Shell> shells;
  {
    const check::Components comp = check::face_components(mesh);
    shells.resize(static_cast<std::size_t>(comp.count));
    for (auto& sh : shells) {
      sh.lo = Vector3d::Constant(std::numeric_limits<double>::infinity());
      sh.hi = -sh.lo;
    }
    for (std::size_t f = 0; f < tris.size(); ++f) {
      Shell& sh = shells[static_cast<std::size_t>(comp.face_component[f])];
      sh.tris.push_back(tris[f]);
      for (int v : tris[f]) {
        sh.lo = sh.lo.cwiseMin(start[static_cast<std::size_t>(v)]);
        sh.hi = sh.hi.cwiseMax(start[static_cast<std::size_t>(v)]);
      }
    }
  }
  double h = params.fine_step_mm > 0 ? params.fine_step_mm : sxy / 3.0;
  for (;;) {
    std::size_t cells = 0;
    for (Shell& sh : shells) {
      for (int a = 0; a < 3; ++a)
        sh.grid.n[a] = std::max(2, static_cast<int>(std::ceil((sh.hi[a] - sh.lo[a] + 2 * margin) / h)));
      cells += static_cast<std::size_t>(sh.grid.n[0]) * sh.grid.n[1] * sh.grid.n[2];
    }
    if (cells <= params.max_fine_cells) break;
    h *= std::cbrt(static_cast<double>(cells) / static_cast<double>(params.max_fine_cells)) * 1.01;
  }
  for (Shell& sh : shells) {
    sh.grid.origin = sh.lo - Vector3d::Constant(margin);
    sh.grid.h = h;
    sh.grid.v.assign(static_cast<std::size_t>(sh.grid.n[0]) * sh.grid.n[1] * sh.grid.n[2], 0.0f);
    rep.fine_cells += sh.grid.v.size();
  }
  rep.fine_step_mm = h;
  rep.shells = shells.size();
  auto blurred_solid = [&](const Vector3d& q) {
    double b = 0;
    for (const Shell& sh : shells) b += sh.grid.sample(q);
    return b;
  };
  const double sigma_cells[3] = {sxy / h, sxy / h, sz / h};

  // Band: the voxels within band_sigmas (in σ units) of a vertex, with room for the shifts.
  Band band;
  {
    const double reach = params.band_sigmas;
    VoxelBox box;
    box.lo[0] = std::max(0, static_cast<int>(std::floor((lo.x() - reach * sxy) / g.spacing_x_mm)));
    box.hi[0] = std::min(g.nx - 1, static_cast<int>(std::ceil((hi.x() + reach * sxy) / g.spacing_x_mm)));
    box.lo[1] = std::max(0, static_cast<int>(std::floor((lo.y() - reach * sxy) / g.spacing_y_mm)));
    box.hi[1] = std::min(g.ny - 1, static_cast<int>(std::ceil((hi.y() + reach * sxy) / g.spacing_y_mm)));
    box.lo[2] = std::max(0, static_cast<int>(std::floor(g.fractional_slice(lo.z() - reach * sz))));
    box.hi[2] = std::min(g.nz - 1, static_cast<int>(std::ceil(g.fractional_slice(hi.z() + reach * sz))));
    if (box.empty()) return skip("the mesh lies outside the volume");
    std::vector<std::uint8_t> in(box.voxel_count(), 0);
    for (const Vector3d& p : start) {
      const int i0 = std::max(box.lo[0], static_cast<int>(std::floor((p.x() - reach * sxy) / g.spacing_x_mm)));
      const int i1 = std::min(box.hi[0], static_cast<int>(std::ceil((p.x() + reach * sxy) / g.spacing_x_mm)));
      const int j0 = std::max(box.lo[1], static_cast<int>(std::floor((p.y() - reach * sxy) / g.spacing_y_mm)));
      const int j1 = std::min(box.hi[1], static_cast<int>(std::ceil((p.y() + reach * sxy) / g.spacing_y_mm)));
      const int k0 = std::max(box.lo[2], static_cast<int>(std::floor(g.fractional_slice(p.z() - reach * sz))));
      const int k1 = std::min(box.hi[2], static_cast<int>(std::ceil(g.fractional_slice(p.z() + reach * sz))));
      for (int k = k0; k <= k1; ++k) {
        const double dz = (g.slice_z_mm[static_cast<std::size_t>(k)] - p.z()) / sz;
        for (int j = j0; j <= j1; ++j) {
          const double dy = (j * g.spacing_y_mm - p.y()) / sxy;
          for (int i = i0; i <= i1; ++i) {
            const double dx = (i * g.spacing_x_mm - p.x()) / sxy;
            if (dx * dx + dy * dy + dz * dz <= reach * reach) in[box.index(i, j, k)] = 1;
          }
        }
      }
    }
    // Foreign bone: above foreign_above and not kept by the mask.
    const bool foreign = !std::isnan(params.foreign_above) && mask != nullptr && mask->grid.voxel_count() == g.voxel_count();
    std::vector<std::uint8_t> alien;
    if (foreign) {
      alien.assign(box.voxel_count(), 0);
      for (int k = box.lo[2]; k <= box.hi[2]; ++k)
        for (int j = box.lo[1]; j <= box.hi[1]; ++j)
          for (int i = box.lo[0]; i <= box.hi[0]; ++i)
            alien[box.index(i, j, k)] = volume.at(i, j, k) > params.foreign_above && mask->at(i, j, k) == 0;
    }
    const int ri = static_cast<int>(std::ceil(reach * sxy / g.spacing_x_mm)), rj = static_cast<int>(std::ceil(reach * sxy / g.spacing_y_mm));
    const int rk = static_cast<int>(std::ceil(reach * sz / std::max(1e-9, g.mean_slice_step_mm())));
    // Whether foreign bone lies within the band's reach of voxel (i, j, k).
    auto near_foreign = [&](int i, int j, int k) {
      for (int kk = std::max(box.lo[2], k - rk); kk <= std::min(box.hi[2], k + rk); ++kk)
        for (int jj = std::max(box.lo[1], j - rj); jj <= std::min(box.hi[1], j + rj); ++jj)
          for (int ii = std::max(box.lo[0], i - ri); ii <= std::min(box.hi[0], i + ri); ++ii)
            if (alien[box.index(ii, jj, kk)]) return true;
      return false;
    };
    for (int k = box.lo[2]; k <= box.hi[2]; ++k)
      for (int j = box.lo[1]; j <= box.hi[1]; ++j)
        for (int i = box.lo[0]; i <= box.hi[0]; ++i) {
          if (!in[box.index(i, j, k)]) continue;
          if (foreign && near_foreign(i, j, k)) {
            ++rep.excluded_voxels;
            continue;
          }
          band.centre.push_back(g.grid_mm(i, j, k));
          band.value.push_back(volume.at(i, j, k));
          band.voxel.push_back({i, j, k});
        }
  }
  std::size_t nb = band.centre.size();
  rep.band_voxels = nb;
  if (nb < 100) return skip("fewer than 100 voxels near the surface");

  // 1-rings for the roughness penalty.
  std::vector<std::vector<int>> nbr(nv);
  for (const auto& f : tris)
    for (int e = 0; e < 3; ++e) {
      const int u = f[e], v = f[(e + 1) % 3];
      if (u < v) {
        nbr[static_cast<std::size_t>(u)].push_back(v);
        nbr[static_cast<std::size_t>(v)].push_back(u);
      }
    }
  // Mean of vertex i's 1-ring neighbours in `p` (i must have neighbours).
  auto ring_mean = [&](const std::vector<Vector3d>& p, std::size_t i) {
    Vector3d m = Vector3d::Zero();
    for (int j : nbr[i]) m += p[static_cast<std::size_t>(j)];
    return Vector3d(m / static_cast<double>(nbr[i].size()));
  };

  const double norm_g = 1.0 / (std::pow(2.0 * M_PI, 1.5) * sxy * sxy * sz);
  const double reach2 = params.band_sigmas * params.band_sigmas;
  std::vector<double> d(nv, 0.0);  // total displacement along dir
  std::vector<Vector3d> pos = start;
  std::vector<double> pred(nb), resid(nb);
  const bool fit_levels = std::isnan(params.tissue_level);
  double a = fit_levels ? 0.0 : params.tissue_level, b = fit_levels ? 0.0 : params.bone_level - params.tissue_level;
  rep.levels_fitted = fit_levels;

  // The forward model at `p`: B at every band voxel (the fine grid keeps the blurred solid).
  auto predict = [&](const std::vector<Vector3d>& p) {
    for (Shell& sh : shells) {
      voxelise(p, sh.tris, sh.grid);
      blur(sh.grid, sigma_cells);
    }
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nb, 1024), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t v = r.begin(); v != r.end(); ++v) pred[v] = blurred_solid(band.centre[v]);
    });
  };
  // The residuals image − (a + b B) and their RMS; `refit`: a and b by least squares first.
  auto residuals = [&](bool refit) {
    if (refit && fit_levels) {
      double sb = 0, sbb = 0, si = 0, sbi = 0;
      for (std::size_t v = 0; v < nb; ++v) {
        sb += pred[v];
        sbb += pred[v] * pred[v];
        si += band.value[v];
        sbi += pred[v] * band.value[v];
      }
      const double n = static_cast<double>(nb), det = n * sbb - sb * sb;
      if (det > 0) {
        b = (n * sbi - sb * si) / det;
        a = (si - b * sb) / n;
      }
    }
    double ss = 0;
    for (std::size_t v = 0; v < nb; ++v) {
      resid[v] = band.value[v] - a - b * pred[v];
      ss += resid[v] * resid[v];
    }
    return std::sqrt(ss / static_cast<double>(nb));
  };

  predict(pos);
  double rms = residuals(true);
  if (!(b > 0)) return skip("the grey values do not rise into the mesh (fitted contrast <= 0)");

  // The model's check, region by region: with a tissue level and a contrast fitted in the
  // region alone, the grey values on each side of the edge must lie about their level within
  // max_level_spread of the contrast, and the contrast near the one the fit uses. Only the
  // vertices of regions that pass move; the others stay where they are, and the voxels of the
  // regions that fail do not enter the fit. Regions are cubes of region_mm in the grid frame.
  std::vector<char> free_vertex(nv, 0);
  std::vector<std::int64_t> keys;      // the judged regions' keys, sorted
  std::vector<char> region_ok;         // per key
  auto key_of = [&](const Vector3d& q) {
    auto c = [&](double x) { return static_cast<std::int64_t>(std::floor(x / params.region_mm)) + (std::int64_t{1} << 20); };
    return (c(q.x()) << 42) | (c(q.y()) << 21) | c(q.z());
  };
  {
    std::vector<std::int64_t> vkey(nb);
    for (std::size_t v = 0; v < nb; ++v) vkey[v] = key_of(band.centre[v]);
    keys = vkey;
    std::sort(keys.begin(), keys.end());
    keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
    const std::size_t nr = keys.size();
    std::vector<std::size_t> rid(nb);
    for (std::size_t v = 0; v < nb; ++v)
      rid[v] = static_cast<std::size_t>(std::lower_bound(keys.begin(), keys.end(), vkey[v]) - keys.begin());
    struct Sums {
      double n = 0, sb = 0, sbb = 0, si = 0, sbi = 0;  // least squares of value on B
      double tissue_ss = 0, bone_ss = 0, all_ss = 0;
      std::size_t tissue_n = 0, bone_n = 0;
    };
    std::vector<Sums> acc(nr);
    for (std::size_t v = 0; v < nb; ++v) {
      Sums& q = acc[rid[v]];
      q.n += 1;
      q.sb += pred[v];
      q.sbb += pred[v] * pred[v];
      q.si += band.value[v];
      q.sbi += pred[v] * band.value[v];
    }
    rep.regions.resize(nr);
    for (std::size_t r = 0; r < nr; ++r) {
      ImageFitRegion& reg = rep.regions[r];
      const std::int64_t k = keys[r], mask21 = (std::int64_t{1} << 21) - 1;
      const std::int64_t cell[3] = {(k >> 42) - (std::int64_t{1} << 20), ((k >> 21) & mask21) - (std::int64_t{1} << 20),
                                    (k & mask21) - (std::int64_t{1} << 20)};
      for (int a = 0; a < 3; ++a) reg.centre_mm[a] = (static_cast<double>(cell[a]) + 0.5) * params.region_mm;
      const Sums& q = acc[r];
      reg.voxels = static_cast<std::size_t>(q.n);
      const double det = q.n * q.sbb - q.sb * q.sb;
      if (det > 0) {
        reg.bone_contrast = (q.n * q.sbi - q.sb * q.si) / det;
        reg.tissue_level = (q.si - reg.bone_contrast * q.sb) / q.n;
      }
    }
    // The noise: differences of a side's voxel and its +i neighbour on the same side.
    std::vector<std::vector<float>> diffs(nr);
    for (std::size_t v = 0; v < nb; ++v) {
      const bool tissue_side = pred[v] < 0.05, bone_side = pred[v] > 0.95;
      const auto [i, j, k] = band.voxel[v];
      if (!(tissue_side || bone_side) || i + 1 >= g.nx) continue;
      const double bq = blurred_solid(g.grid_mm(i + 1, j, k));
      if (tissue_side ? bq < 0.05 : bq > 0.95) diffs[rid[v]].push_back(std::abs(volume.at(i + 1, j, k) - static_cast<float>(band.value[v])));
    }
    // Tissue side (B < 0.05) and bone side (B > 0.95) about the region's levels.
    for (std::size_t v = 0; v < nb; ++v) {
      Sums& q = acc[rid[v]];
      const ImageFitRegion& reg = rep.regions[rid[v]];
      const double e_all = band.value[v] - reg.tissue_level - reg.bone_contrast * pred[v];
      q.all_ss += e_all * e_all;
      if (pred[v] < 0.05) {
        const double e = band.value[v] - reg.tissue_level;
        q.tissue_ss += e * e;
        ++q.tissue_n;
      } else if (pred[v] > 0.95) {
        const double e = band.value[v] - reg.tissue_level - reg.bone_contrast;
        q.bone_ss += e * e;
        ++q.bone_n;
      }
    }
    // A side with fewer voxels than this is not judged (bone thinner than the blur has no
    // voxel at B > 0.95: there the levels come from the regions that show them).
    constexpr std::size_t kSideVoxels = 20;
    std::vector<char> spread_ok(nr, 0), keep_voxels(nr, 0);
    for (std::size_t r = 0; r < nr; ++r) {
      ImageFitRegion& reg = rep.regions[r];
      const Sums& q = acc[r];
      char text[160];
      if (reg.voxels < params.min_region_voxels) {
        // Not evidence against the model: its voxels still inform the free vertices nearby
        // (the band of a region's vertices reaches into its neighbours), its own vertices stay.
        std::snprintf(text, sizeof text, "too few voxels to judge (%zu < %zu)", reg.voxels, params.min_region_voxels);
        reg.refused_because = text;
        keep_voxels[r] = 1;
        continue;
      }
      if (!(reg.bone_contrast > 0)) {
        reg.refused_because = "no contrast: the grey values do not rise into the mesh here";
        continue;
      }
      reg.tissue_spread = q.tissue_n ? std::sqrt(q.tissue_ss / static_cast<double>(q.tissue_n)) / reg.bone_contrast : 0.0;
      reg.bone_spread = q.bone_n ? std::sqrt(q.bone_ss / static_cast<double>(q.bone_n)) / reg.bone_contrast : 0.0;
      std::vector<float>& dr = diffs[r];
      if (dr.size() >= kSideVoxels) {  // 1.4826 MAD of the differences, over √2 for one voxel's noise
        std::nth_element(dr.begin(), dr.begin() + static_cast<std::ptrdiff_t>(dr.size() / 2), dr.end());
        reg.noise = 1.4826 * dr[dr.size() / 2] / std::sqrt(2.0) / reg.bone_contrast;
      }
      // What a side's spread and the residual may be: max_level_spread, and where the noise is
      // measured, max_noise_ratio times it — or times the model's own error where the image is
      // (nearly) noiseless: 3 % of the contrast, what the fine grid and the Gaussian standing
      // in for the slice's box leave on a noiseless phantom.
      constexpr double kModelError = 0.03;
      const double bound = reg.noise > 0 || dr.size() >= kSideVoxels
                               ? std::min(params.max_level_spread, params.max_noise_ratio * std::max(reg.noise, kModelError))
                               : params.max_level_spread;
      if (q.tissue_n >= kSideVoxels && reg.tissue_spread > bound) {
        std::snprintf(text, sizeof text, "tissue side not one level (spread %.2f of the contrast, noise %.2f)", reg.tissue_spread,
                      reg.noise);
        reg.refused_because = text;
        continue;
      }
      if (q.bone_n >= kSideVoxels && reg.bone_spread > bound) {
        std::snprintf(text, sizeof text, "bone side not one level (spread %.2f of the contrast, noise %.2f)", reg.bone_spread,
                      reg.noise);
        reg.refused_because = text;
        continue;
      }
      // The edge: the residual over all the voxels (own levels) against the same bounds.
      reg.residual = std::sqrt(q.all_ss / q.n) / reg.bone_contrast;
      if (reg.residual > bound) {
        std::snprintf(text, sizeof text,
                      "the blurred step does not explain the edge (residual %.2f of the contrast, noise %.2f)",
                      reg.residual, reg.noise);
        reg.refused_because = text;
        continue;
      }
      spread_ok[r] = 1;
    }
    // The reference levels: voxel-weighted medians over the regions that passed, of the tissue
    // level where a region shows its tissue side and of the bone level where it shows its bone
    // side (a pooled fit would sit between two populations, e.g. air and brain around a skull,
    // and pass both). Each such region is judged against them.
    auto weighted_median = [](std::vector<std::pair<double, double>> values) {
      std::sort(values.begin(), values.end());
      double total = 0, run = 0;
      for (const auto& v : values) total += v.second;
      for (const auto& v : values)
        if ((run += v.second) >= 0.5 * total) return v.first;
      return std::numeric_limits<double>::quiet_NaN();
    };
    std::vector<std::pair<double, double>> tissue_levels, bone_levels;  // (level, voxels)
    for (std::size_t r = 0; r < nr; ++r) {
      if (!spread_ok[r]) continue;
      const ImageFitRegion& reg = rep.regions[r];
      if (acc[r].tissue_n >= kSideVoxels) tissue_levels.emplace_back(reg.tissue_level, acc[r].n);
      if (acc[r].bone_n >= kSideVoxels) bone_levels.emplace_back(reg.tissue_level + reg.bone_contrast, acc[r].n);
    }
    // Given levels are the reference.
    const double tissue_ref = fit_levels ? weighted_median(tissue_levels) : params.tissue_level;
    const double bone_ref = fit_levels ? weighted_median(bone_levels) : params.bone_level;
    const double tolerance = params.max_level_offset * (bone_ref - tissue_ref);
    region_ok.assign(nr, 0);
    for (std::size_t r = 0; r < nr; ++r) {
      if (!spread_ok[r]) continue;
      ImageFitRegion& reg = rep.regions[r];
      char text[160];
      if (!(tolerance > 0)) {
        reg.refused_because =
            "levels off the fit's: none known (no region shows a tissue and a bone side of one level: bone thinner than "
            "the blur everywhere, give the levels)";
        continue;
      }
      if (acc[r].tissue_n >= kSideVoxels && std::abs(reg.tissue_level - tissue_ref) > tolerance) {
        std::snprintf(text, sizeof text, "levels off the fit's: tissue %.0f against the regions' median %.0f", reg.tissue_level,
                      tissue_ref);
        reg.refused_because = text;
        continue;
      }
      const double bone_level = reg.tissue_level + reg.bone_contrast;
      if (acc[r].bone_n >= kSideVoxels && std::abs(bone_level - bone_ref) > tolerance) {
        std::snprintf(text, sizeof text, "levels off the fit's: bone %.0f against the regions' median %.0f", bone_level,
                      bone_ref);
        reg.refused_because = text;
        continue;
      }
      reg.fitted = true;
      region_ok[r] = 1;
      keep_voxels[r] = 1;
      ++rep.regions_fitted;
    }
    // The voxels of the regions where the model fails leave the band.
    std::size_t kept = 0;
    for (std::size_t v = 0; v < nb; ++v)
      if (keep_voxels[rid[v]]) {
        band.centre[kept] = band.centre[v];
        band.value[kept] = band.value[v];
        pred[kept] = pred[v];
        ++kept;
      }
    nb = kept;
    band.centre.resize(nb);
    band.value.resize(nb);
    pred.resize(nb);
    resid.resize(nb);
    for (std::size_t i = 0; i < nv; ++i) {
      const auto it = std::lower_bound(keys.begin(), keys.end(), key_of(start[i]));
      if (it != keys.end() && *it == key_of(start[i])) {
        const std::size_t r = static_cast<std::size_t>(it - keys.begin());
        ++rep.regions[r].vertices;
        free_vertex[i] = region_ok[r];
      }
      rep.vertices_free += free_vertex[i] ? 1 : 0;
    }
  }
  // Counts of the reasons, for the one-line summary.
  auto refusals = [&]() {
    std::size_t few = 0, tissue = 0, bone = 0, edge = 0, other = 0;
    for (const ImageFitRegion& reg : rep.regions) {
      if (reg.fitted) continue;
      const std::string& w = reg.refused_because;
      if (w.rfind("too few", 0) == 0) ++few;
      else if (w.rfind("tissue", 0) == 0) ++tissue;
      else if (w.rfind("bone", 0) == 0) ++bone;
      else if (w.rfind("the blurred step", 0) == 0) ++edge;
      else ++other;
    }
    std::string text;
    auto add = [&](std::size_t c, const char* what) {
      if (c == 0) return;
      if (!text.empty()) text += ", ";
      text += std::to_string(c) + " " + what;
    };
    add(tissue, "with two tissue levels or an inhomogeneous tissue side");
    add(bone, "with an inhomogeneous bone side (cancellous bone, partial volume)");
    add(edge, "whose edge the blurred step does not explain");
    add(other, "with levels off the fit's");
    add(few, "too small to judge");
    return text;
  };
  if (rep.regions_fitted == 0 || rep.vertices_free == 0)
    return skip("the imaging model fits none of the " + std::to_string(rep.regions.size()) + " regions: " + refusals());
  rms = residuals(true);  // levels over the fitted regions only
  rep.rms_residual_before = rms;
  if (!(b > 0)) return skip("the grey values do not rise into the mesh (fitted contrast <= 0)");

  // The penalty's operator: y += λ DᵀWD x + μ x, D = I − (mean over the 1-ring), W = diag(w).
  std::vector<double> umb(nv), wgt(nv, 1.0);
  auto add_penalty = [&](const std::vector<double>& x, std::vector<double>& y, double lambda, double mu) {
    for (std::size_t i = 0; i < nv; ++i) {
      double m = 0;
      for (int j : nbr[i]) m += x[static_cast<std::size_t>(j)];
      umb[i] = wgt[i] * (nbr[i].empty() ? 0.0 : x[i] - m / static_cast<double>(nbr[i].size()));
    }
    for (std::size_t i = 0; i < nv; ++i) {
      double t = umb[i];
      for (int j : nbr[i]) t -= umb[static_cast<std::size_t>(j)] / static_cast<double>(nbr[static_cast<std::size_t>(j)].size());
      y[i] += lambda * t + mu * x[i];
    }
  };
  // Calls on_face(i0, i1, i2) for every face that `pn` leaves below min_radius_ratio — with
  // spare_unspoiled, not those at least as good as at `pos` — and returns whether one of the calls
  // returned true.
  auto faces_below_bound = [&](const std::vector<Vector3d>& pn, bool spare_unspoiled, const auto& on_face) {
    bool any = false;
    for (const auto& f : tris) {
      const auto i0 = static_cast<std::size_t>(f[0]), i1 = static_cast<std::size_t>(f[1]), i2 = static_cast<std::size_t>(f[2]);
      const double after = check::radius_ratio(pn[i0], pn[i1], pn[i2]);
      if (after >= params.min_radius_ratio) continue;
      if (spare_unspoiled && after >= check::radius_ratio(pos[i0], pos[i1], pos[i2])) continue;
      if (on_face(i0, i1, i2)) any = true;
    }
    return any;
  };
  // A step must not spoil a triangle: the vertices of a face it would take below
  // min_radius_ratio (and below what the face had) take half their step, repeatedly, and at
  // last none (a vertex held back can spoil a neighbour's face in turn).
  auto hold_shape = [&](std::vector<Vector3d>& pn, std::vector<double>& dn, std::vector<Vector3d>& glide) {
    std::size_t held = 0;
    constexpr int kHalvings = 6;
    for (int round = 0; round <= kHalvings + 2; ++round) {
      std::vector<char> hold(nv, 0);
      const bool any = faces_below_bound(pn, true, [&](std::size_t i0, std::size_t i1, std::size_t i2) {
        bool moved = false;
        for (std::size_t v : {i0, i1, i2})
          if (pn[v] != pos[v]) hold[v] = 1, moved = true;
        return moved;
      });
      if (!any) break;
      for (std::size_t i = 0; i < nv; ++i)
        if (hold[i]) {
          dn[i] = round < kHalvings ? 0.5 * (d[i] + dn[i]) : d[i];
          if (round >= kHalvings) glide[i] = Vector3d::Zero();
          pn[i] = round < kHalvings ? Vector3d(start[i] + glide[i] + dn[i] * dir[i]) : pos[i];
          ++held;
        }
    }
    return held;
  };
  // Before holding a step back, the vertices of the faces it leaves below min_radius_ratio
  // (spoiled by it, or below before) glide in their tangent planes toward their 1-ring's centroid
  // (a few Jacobi passes, half a step each): a thin tip the fit moves out stretches its
  // triangles, and this evens them out while it changes the surface only to second order. What
  // glides is kept in `glide` (the start moves with it if the step is taken).
  auto relax_shape = [&](std::vector<Vector3d>& pn, std::vector<Vector3d>& glide) {
    std::size_t moved = 0;
    std::vector<Vector3d> vn;
    std::vector<double> va;
    for (int pass = 0; pass < params.relax_passes; ++pass) {
      std::vector<char> mark(nv, 0);
      if (!faces_below_bound(pn, false, [&](std::size_t i0, std::size_t i1, std::size_t i2) {
            mark[i0] = mark[i1] = mark[i2] = 1;
            return true;
          }))
        break;
      normals_and_areas(pn, tris, vn, va);
      std::vector<Vector3d> next = pn;
      for (std::size_t i = 0; i < nv; ++i) {
        if (!mark[i] || !free_vertex[i] || nbr[i].empty()) continue;
        Vector3d t = ring_mean(pn, i) - pn[i];
        t -= t.dot(vn[i]) * vn[i];
        next[i] = pn[i] + 0.5 * t;
        glide[i] += 0.5 * t;
        ++moved;
      }
      pn.swap(next);
    }
    return moved;
  };
  std::vector<std::size_t> row_start(nb + 1);
  std::vector<int> col;
  std::vector<double> val;
  for (int it = 0; it < params.iterations; ++it) {
    std::vector<Vector3d> nrm;
    std::vector<double> ar;
    normals_and_areas(pos, tris, nrm, ar);
    // Where the blurred solid at the surface is far from ½ the edge is not an isolated one (thin
    // or strongly curved bone, a concave crease): the penalty's weight drops there from 1 to
    // irregular_weight.
    for (std::size_t i = 0; i < nv; ++i) {
      const double dev = (blurred_solid(pos[i]) - 0.5) / params.regular_edge_tolerance;
      wgt[i] = params.irregular_weight + (1.0 - params.irregular_weight) * std::exp(-dev * dev);
    }
    // Jacobian rows: ∂(a + b B(v))/∂d_i ≈ b · area_i · G(v − p_i).
    const pointcloud::KdTree tree(pos);
    std::vector<std::vector<std::pair<int, double>>> rows(nb);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nb, 256), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t v = r.begin(); v != r.end(); ++v) {
        const Vector3d& q = band.centre[v];
        auto& row = rows[v];
        for (const pointcloud::Neighbour& nb_i : tree.radius(q, params.band_sigmas * smax)) {
          const auto i = static_cast<std::size_t>(nb_i.index);
          const Vector3d dd = q - pos[i];
          const double e = (dd.x() * dd.x() + dd.y() * dd.y()) / (sxy * sxy) + dd.z() * dd.z() / (sz * sz);
          if (e <= reach2) row.emplace_back(nb_i.index, b * ar[i] * norm_g * std::exp(-0.5 * e));
        }
        std::sort(row.begin(), row.end());
      }
    });
    col.clear();
    val.clear();
    for (std::size_t v = 0; v < nb; ++v) {
      row_start[v] = col.size();
      for (const auto& [i, w] : rows[v]) {
        col.push_back(i);
        val.push_back(w);
      }
    }
    row_start[nb] = col.size();
    rows = {};
    rep.jacobian_entries = col.size();

    // Normal equations of ‖r − Jx‖² + λ Σ w_i (ũ_i + (Dx)_i)² + μ Σ (d_i + x_i)²:
    // (JᵀJ + λDᵀWD + μI) x = Jᵀr − λDᵀWũ − μd, by Jacobi-preconditioned conjugate gradients.
    // ũ_i is the surface's roughness at the current positions: the normal component of the
    // umbrella u_i = (p_i − mean p_j)·n_i less its smoothed version (a surface of smoothly
    // varying curvature costs nothing). λ is relative to the mean of diag(JᵀJ) and scales with
    // the relative noise squared (the prior against the image's evidence).
    std::vector<double> diag(nv, 0.0);
    for (std::size_t e = 0; e < col.size(); ++e) diag[static_cast<std::size_t>(col[e])] += val[e] * val[e];
    double mean_diag = 0;
    std::size_t seen = 0;
    for (double x : diag)
      if (x > 0) {
        mean_diag += x;
        ++seen;
      }
    if (seen == 0) break;
    mean_diag /= static_cast<double>(seen);
    const double relative_noise = rms / b;
    const double noise_factor = std::clamp(relative_noise * relative_noise / (kReferenceNoise * kReferenceNoise), 0.01, 100.0);
    const double lambda = params.smoothness * noise_factor * mean_diag, mu = params.damping * mean_diag;
    rep.smoothness_used = params.smoothness * noise_factor;
    std::vector<double> tmp(nb);
    auto apply = [&](const std::vector<double>& x, std::vector<double>& y) {
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nb, 1024), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t v = r.begin(); v != r.end(); ++v) {
          double s = 0;
          for (std::size_t e = row_start[v]; e < row_start[v + 1]; ++e) s += val[e] * x[static_cast<std::size_t>(col[e])];
          tmp[v] = s;
        }
      });
      std::fill(y.begin(), y.end(), 0.0);
      for (std::size_t v = 0; v < nb; ++v)
        for (std::size_t e = row_start[v]; e < row_start[v + 1]; ++e) y[static_cast<std::size_t>(col[e])] += val[e] * tmp[v];
      add_penalty(x, y, lambda, mu);
    };
    std::vector<double> rhs(nv, 0.0);
    for (std::size_t v = 0; v < nb; ++v)
      for (std::size_t e = row_start[v]; e < row_start[v + 1]; ++e) rhs[static_cast<std::size_t>(col[e])] += val[e] * resid[v];
    {
      std::vector<double> u(nv, 0.0), su(nv), tmpu(nv);
      for (std::size_t i = 0; i < nv; ++i) {
        if (nbr[i].empty()) continue;
        u[i] = (pos[i] - ring_mean(pos, i)).dot(nrm[i]);
      }
      su = u;
      for (int pass = 0; pass < params.roughness_passes; ++pass) {
        for (std::size_t i = 0; i < nv; ++i) {
          double m = su[i];
          for (int j : nbr[i]) m += su[static_cast<std::size_t>(j)];
          tmpu[i] = m / static_cast<double>(nbr[i].size() + 1);
        }
        su.swap(tmpu);
      }
      for (std::size_t i = 0; i < nv; ++i) umb[i] = wgt[i] * (u[i] - su[i]);
      for (std::size_t i = 0; i < nv; ++i) {
        double t = umb[i];
        for (int j : nbr[i]) t -= umb[static_cast<std::size_t>(j)] / static_cast<double>(nbr[static_cast<std::size_t>(j)].size());
        rhs[i] -= lambda * t + mu * d[i];
      }
    }
    std::vector<double> pre(nv);
    for (std::size_t i = 0; i < nv; ++i) {
      double pd = wgt[i];  // diagonal of DᵀWD
      for (int j : nbr[i]) {
        const double dj = static_cast<double>(nbr[static_cast<std::size_t>(j)].size());
        pd += wgt[static_cast<std::size_t>(j)] / (dj * dj);
      }
      pre[i] = 1.0 / (diag[i] + lambda * pd + mu + 1e-300);
    }
    // Conjugate gradients on the free vertices only (the others' rows and columns are cut out:
    // their residual and search direction stay 0, so x stays 0 there).
    std::vector<double> x(nv, 0.0), r = rhs, z(nv), p(nv), ap(nv);
    for (std::size_t i = 0; i < nv; ++i) {
      if (!free_vertex[i]) r[i] = 0;
      z[i] = pre[i] * r[i];
    }
    p = z;
    double rz = dot(r, z);
    const double rz0 = rz;
    for (int cg = 0; cg < params.solver_iterations && rz > 1e-20 * rz0; ++cg) {
      apply(p, ap);
      for (std::size_t i = 0; i < nv; ++i)
        if (!free_vertex[i]) ap[i] = 0;
      const double pap = dot(p, ap);
      if (!(pap > 0)) break;
      const double alpha = rz / pap;
      for (std::size_t i = 0; i < nv; ++i) {
        x[i] += alpha * p[i];
        r[i] -= alpha * ap[i];
        z[i] = pre[i] * r[i];
      }
      const double rz1 = dot(r, z);
      const double beta = rz1 / rz;
      rz = rz1;
      for (std::size_t i = 0; i < nv; ++i) p[i] = z[i] + beta * p[i];
    }

    // Take the step; halve it while the residual grows.
    std::vector<double> dn(nv);
    std::vector<Vector3d> pn(nv), glide(nv);
    double step = 1.0, rms_new = rms;
    bool taken = false;
    for (int tries = 0; tries < 3 && !taken; ++tries, step *= 0.5) {
      for (std::size_t i = 0; i < nv; ++i) {
        dn[i] = std::clamp(d[i] + step * x[i], -params.max_shift_mm, params.max_shift_mm);
        pn[i] = start[i] + dn[i] * dir[i];
        glide[i] = Vector3d::Zero();
      }
      rep.vertices_relaxed += relax_shape(pn, glide);
      rep.vertices_held += hold_shape(pn, dn, glide);
      predict(pn);
      rms_new = residuals(false);
      taken = rms_new < rms;
    }
    if (!taken) break;
    d.swap(dn);
    pos.swap(pn);
    for (std::size_t i = 0; i < nv; ++i) start[i] += glide[i];
    rms = residuals(true);  // a and b re-fitted at the new surface
    ++rep.iterations;
  }
  rep.rms_residual_after = rms;
  rep.tissue_level = a;
  rep.bone_contrast = b;
  double sum = 0, sum_abs = 0;
  for (std::size_t i = 0; i < nv; ++i) {
    sum += d[i];
    sum_abs += std::abs(d[i]);
    rep.max_abs_shift_mm = std::max(rep.max_abs_shift_mm, std::abs(d[i]));
    if (std::abs(d[i]) >= params.max_shift_mm) ++rep.shifts_clamped;
  }
  rep.mean_shift_mm = sum / static_cast<double>(nv);
  rep.mean_abs_shift_mm = sum_abs / static_cast<double>(nv);
  for (std::size_t i = 0; i < nv; ++i) {
    const auto it = std::lower_bound(keys.begin(), keys.end(), key_of(mesh.vertices[i]));
    if (it != keys.end() && *it == key_of(mesh.vertices[i]) && free_vertex[i])
      rep.regions[static_cast<std::size_t>(it - keys.begin())].mean_shift_mm += d[i];
  }
  for (ImageFitRegion& reg : rep.regions)
    if (reg.fitted && reg.vertices > 0) reg.mean_shift_mm /= static_cast<double>(reg.vertices);
  res.mesh.vertices = std::move(pos);
  const double volume_before = check::signed_volume_mm3(mesh);
  rep.volume_change_mm3 = check::signed_volume_mm3(res.mesh) - volume_before;
  rep.run = true;
  const double change = volume_before != 0 ? rep.volume_change_mm3 / std::abs(volume_before) : 0.0;
  char text[400];
  const std::string refused = refusals();
  std::snprintf(text, sizeof text,
                "the model fits %zu of %zu regions (%zu of %zu vertices free%s%s); there the surface moved by %+.3f mm on "
                "average, the volume by %+.2f %%, the residual %.1f -> %.1f",
                rep.regions_fitted, rep.regions.size(), rep.vertices_free, nv, refused.empty() ? "" : "; not fitted: ",
                refused.c_str(), rep.vertices_free ? sum / static_cast<double>(rep.vertices_free) : 0.0, 100.0 * change,
                rep.rms_residual_before, rep.rms_residual_after);
  rep.why = text;
  if (std::abs(change) > params.max_volume_change) {
    // Not applied: beyond the bound the fit would rewrite the segmentation, not refine its edge.
    rep.refused = true;
    res.mesh.vertices = mesh.vertices;
    std::snprintf(text, sizeof text, "not applied: it would change the volume by %+.2f %% (more than %.0f %%); ",
                  100.0 * change, 100.0 * params.max_volume_change);
    rep.why = text + rep.why;
  }
  rep.seconds = clock.seconds();
  return res;
}

}  // namespace ctmesh::imagefit
