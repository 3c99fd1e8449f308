#include "core/volume.h"

#include <Eigen/Dense>
#include <algorithm>

#include <cmath>
#include <sstream>

#include "core/errors.h"

namespace ctmesh {

Grid Grid::uniform(int nx, int ny, int nz, double sx_mm, double sy_mm, double sz_mm) {
  Grid g;
  g.nx = nx;
  g.ny = ny;
  g.nz = nz;
  g.spacing_x_mm = sx_mm;
  g.spacing_y_mm = sy_mm;
  g.slice_z_mm.resize(static_cast<std::size_t>(std::max(nz, 0)));
  for (int k = 0; k < nz; ++k) g.slice_z_mm[static_cast<std::size_t>(k)] = k * sz_mm;
  return g;
}

double Grid::slice_z_at(double k) const {
  const auto& z = slice_z_mm;
  if (z.empty()) return 0.0;
  if (z.size() == 1) return z[0];
  const double last = static_cast<double>(z.size() - 1);
  if (k <= 0.0) return z[0] + k * (z[1] - z[0]);
  if (k >= last) return z.back() + (k - last) * (z.back() - z[z.size() - 2]);
  const auto k0 = static_cast<std::size_t>(std::floor(k));
  const double t = k - static_cast<double>(k0);
  return (1.0 - t) * z[k0] + t * z[k0 + 1];
}

double Volume::sample_grid_mm(const Eigen::Vector3d& q, bool* inside) const {
  const Grid& g = grid;
  const double fi = q.x() / g.spacing_x_mm, fj = q.y() / g.spacing_y_mm, fk = g.fractional_slice(q.z());
  const bool in = fi >= 0 && fj >= 0 && fk >= 0 && fi <= g.nx - 1 && fj <= g.ny - 1 && fk <= g.nz - 1;
  if (inside) *inside = in;
  const double ci = std::clamp(fi, 0.0, static_cast<double>(g.nx - 1));
  const double cj = std::clamp(fj, 0.0, static_cast<double>(g.ny - 1));
  const double ck = std::clamp(fk, 0.0, static_cast<double>(g.nz - 1));
  const int i0 = std::min(static_cast<int>(ci), std::max(g.nx - 2, 0));
  const int j0 = std::min(static_cast<int>(cj), std::max(g.ny - 2, 0));
  const int k0 = std::min(static_cast<int>(ck), std::max(g.nz - 2, 0));
  const double ti = ci - i0, tj = cj - j0, tk = ck - k0;
  double value = 0;
  for (int c = 0; c < 8; ++c) {
    const int i = std::min(i0 + (c & 1), g.nx - 1), j = std::min(j0 + ((c >> 1) & 1), g.ny - 1),
              k = std::min(k0 + ((c >> 2) & 1), g.nz - 1);
    const double w = ((c & 1) ? ti : 1 - ti) * (((c >> 1) & 1) ? tj : 1 - tj) * (((c >> 2) & 1) ? tk : 1 - tk);
    value += w * at(i, j, k);
  }
  return value;
}

double Grid::fractional_slice(double zq) const {
  const auto& z = slice_z_mm;
  if (z.size() < 2) return 0.0;
  const auto it = std::upper_bound(z.begin(), z.end(), zq);
  const std::size_t k1 = std::clamp<std::size_t>(static_cast<std::size_t>(it - z.begin()), 1, z.size() - 1);
  return static_cast<double>(k1 - 1) + (zq - z[k1 - 1]) / (z[k1] - z[k1 - 1]);
}

bool Grid::mirrored() const { return axes.determinant() < 0.0; }

double Grid::mean_slice_step_mm() const {
  if (slice_z_mm.size() < 2) return 0.0;
  return (slice_z_mm.back() - slice_z_mm.front()) / static_cast<double>(slice_z_mm.size() - 1);
}

double Grid::slice_step_unevenness() const {
  const double mean = mean_slice_step_mm();
  if (mean <= 0.0) return 0.0;
  double worst = 0.0;
  for (std::size_t k = 1; k < slice_z_mm.size(); ++k)
    worst = std::max(worst, std::abs((slice_z_mm[k] - slice_z_mm[k - 1]) - mean) / mean);
  return worst;
}

void Grid::validate(const std::string& what) const {
  auto fail = [&](const std::string& msg) { throw InvalidInput(what + ": " + msg); };
  if (nx < 1 || ny < 1 || nz < 1) {
    std::ostringstream s;
    s << "dimensions " << nx << "x" << ny << "x" << nz << " must all be >= 1";
    fail(s.str());
  }
  if (!(spacing_x_mm > 0.0) || !(spacing_y_mm > 0.0) || !std::isfinite(spacing_x_mm) ||
      !std::isfinite(spacing_y_mm)) {
    std::ostringstream s;
    s << "pixel spacing " << spacing_x_mm << " x " << spacing_y_mm << " mm must be finite and > 0";
    fail(s.str());
  }
  if (slice_z_mm.size() != static_cast<std::size_t>(nz))
    fail("has " + std::to_string(slice_z_mm.size()) + " slice positions for " + std::to_string(nz) + " slices");
  if (slice_z_mm[0] != 0.0) fail("first slice position must be 0");
  for (std::size_t k = 1; k < slice_z_mm.size(); ++k)
    if (!(slice_z_mm[k] > slice_z_mm[k - 1]) || !std::isfinite(slice_z_mm[k]))
      fail("slice positions must be finite and strictly increasing (slice " + std::to_string(k) + ")");
  if (!origin_lps_mm.allFinite()) fail("origin is not finite");
  const Eigen::Matrix3d gram = axes.transpose() * axes;
  if (!axes.allFinite() || (gram - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-4)
    fail("axis directions are not orthonormal (sheared grid, e.g. gantry tilt)");
}

void Volume::validate() const {
  const std::string what = source.empty() ? std::string("volume") : source;
  grid.validate(what);
  if (values.size() != grid.voxel_count())
    throw InvalidInput(what + ": " + std::to_string(values.size()) + " samples for " +
                       std::to_string(grid.voxel_count()) + " voxels");
  for (std::size_t n = 0; n < values.size(); ++n)
    if (!std::isfinite(values[n]))
      throw InvalidInput(what + ": sample " + std::to_string(n) + " is not finite (NaN or infinity)");
}

const char* to_string(ValueUnit unit) {
  switch (unit) {
    case ValueUnit::hounsfield: return "HU";
    case ValueUnit::raw: return "raw";
  }
  return "raw";
}

}  // namespace ctmesh
