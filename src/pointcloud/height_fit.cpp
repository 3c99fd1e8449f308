#include "pointcloud/height_fit.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>

namespace ctmesh::pointcloud {

void make_frame(const Eigen::Vector3d& n, Eigen::Vector3d& t1, Eigen::Vector3d& t2) {
  const Eigen::Vector3d a = std::abs(n.x()) < 0.6 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  t1 = (a - a.dot(n) * n).normalized();
  t2 = n.cross(t1);
}

Eigen::Vector3d LocalFit::project(const Eigen::Vector3d& x) const {
  const Eigen::Vector3d d = x - origin;
  const double u = d.dot(t1), v = d.dot(t2);
  const double us = u / scale, vs = v / scale;
  const double h = a[0] + a[1] * us + a[2] * vs + a[3] * us * us + a[4] * us * vs + a[5] * vs * vs;
  return origin + u * t1 + v * t2 + h * n;
}

Eigen::Vector3d LocalFit::normal_at(const Eigen::Vector3d& x) const {
  const Eigen::Vector3d d = x - origin;
  const double us = d.dot(t1) / scale, vs = d.dot(t2) / scale;
  const double hu = (a[1] + 2 * a[3] * us + a[4] * vs) / scale;
  const double hv = (a[2] + a[4] * us + 2 * a[5] * vs) / scale;
  return (n - hu * t1 - hv * t2).normalized();
}

double LocalFit::mean_curvature() const {
  // h_uu + h_vv > 0 means the surface bends towards +n (concave seen from outside).
  return -(a[3] + a[5]) / (scale * scale);
}

Eigen::Matrix2d LocalFit::second_fundamental_form() const {
  const double s2 = scale * scale;
  Eigen::Matrix2d ii;
  ii << -2 * a[3] / s2, -a[4] / s2, -a[4] / s2, -2 * a[5] / s2;
  return ii;
}

double LocalFit::max_abs_curvature() const {
  const double huu = 2 * a[3] / (scale * scale), hvv = 2 * a[5] / (scale * scale), huv = a[4] / (scale * scale);
  const double m = 0.5 * (huu + hvv), d = std::sqrt(0.25 * (huu - hvv) * (huu - hvv) + huv * huv);
  return std::max(std::abs(m + d), std::abs(m - d));
}

LocalFit fit_height(const PointCloud& cloud, const std::vector<std::size_t>& idx, const std::vector<double>& w,
                    const Eigen::Vector3d& origin, const Eigen::Vector3d& n, double scale) {
  LocalFit f;
  f.origin = origin;
  f.n = n;
  f.scale = scale > 0 ? scale : 1.0;
  make_frame(n, f.t1, f.t2);
  if (idx.size() < 3) return f;
  Eigen::Matrix<double, 6, 6> m = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> rhs = Eigen::Matrix<double, 6, 1>::Zero();
  for (std::size_t k = 0; k < idx.size(); ++k) {
    const Eigen::Vector3d d = cloud.points[idx[k]] - origin;
    const double u = d.dot(f.t1) / f.scale, v = d.dot(f.t2) / f.scale, h = d.dot(n);
    Eigen::Matrix<double, 6, 1> phi;
    phi << 1, u, v, u * u, u * v, v * v;
    m.noalias() += w[k] * phi * phi.transpose();
    rhs.noalias() += w[k] * h * phi;
  }
  if (!(m(0, 0) > 0)) return f;
  // Ridge on the slope/curvature terms: a support that lies on one slice contour constrains
  // only one tangent direction; the ridge then keeps the unconstrained terms near zero
  // (relative size 1e-4 of the total weight: negligible bias where the data constrain them).
  for (int k = 1; k < 6; ++k) m(k, k) += 1e-4 * m(0, 0);
  const Eigen::Matrix<double, 6, 1> sol = m.ldlt().solve(rhs);
  if (!sol.allFinite()) return f;
  for (int k = 0; k < 6; ++k) f.a[static_cast<std::size_t>(k)] = sol[k];
  f.valid = true;
  return f;
}

namespace {
/// |u4| below this times |u| (per mm) is a plane: the sphere's radius would exceed 1e6 mm.
constexpr double kPlaneRatio = 1e-6;

bool is_plane(const AlgebraicSphere& s) { return std::abs(s.u4) <= kPlaneRatio * s.u.norm(); }

/// Centre (relative to the origin) and squared radius of a sphere that is not a plane; the
/// squared radius is <= 0 for an imaginary sphere (no real zero set).
double squared_radius(const AlgebraicSphere& s, Eigen::Vector3d& centre) {
  centre = -s.u / (2 * s.u4);
  return centre.squaredNorm() - s.u0 / s.u4;
}
}  // namespace

Eigen::Vector3d AlgebraicSphere::project(const Eigen::Vector3d& x) const {
  const Eigen::Vector3d y = x - origin;
  if (is_plane(*this)) return x - (u0 + u.dot(y)) / u.squaredNorm() * u;
  Eigen::Vector3d c;
  const double r2 = squared_radius(*this, c);
  const Eigen::Vector3d d = y - c;
  const double dn = d.norm();
  if (!(r2 > 0) || dn < 1e-12) return x;
  return origin + c + (std::sqrt(r2) / dn) * d;
}

Eigen::Vector3d AlgebraicSphere::normal_at(const Eigen::Vector3d& x) const {
  const Eigen::Vector3d g = u + 2 * u4 * (x - origin);
  return g.norm() > 0 ? Eigen::Vector3d(g.normalized()) : Eigen::Vector3d::UnitZ();
}

AlgebraicSphere fit_algebraic_sphere(const PointCloud& cloud, const std::vector<std::size_t>& idx,
                                     const std::vector<double>& w, const Eigen::Vector3d& origin, double scale) {
  AlgebraicSphere f;
  f.origin = origin;
  if (idx.size() < 4 || !(scale > 0)) return f;
  // In units of `scale` about the origin (conditioning); weighted sums of the closed form.
  double sw = 0, spn = 0, spp = 0;
  Eigen::Vector3d sp = Eigen::Vector3d::Zero(), sn = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < idx.size(); ++k) {
    const Eigen::Vector3d y = (cloud.points[idx[k]] - origin) / scale;
    const Eigen::Vector3d& n = cloud.normals[idx[k]];
    sw += w[k];
    sp += w[k] * y;
    sn += w[k] * n;
    spn += w[k] * y.dot(n);
    spp += w[k] * y.squaredNorm();
  }
  if (!(sw > 0)) return f;
  const double den = spp - sp.squaredNorm() / sw;  // weighted spread of the points, > 0 unless one point
  if (!(den > 1e-12 * sw)) return f;
  const double u4 = 0.5 * (spn - sp.dot(sn) / sw) / den;
  const Eigen::Vector3d u = (sn - 2 * u4 * sp) / sw;
  const double u0 = -(u.dot(sp) + u4 * spp) / sw;
  if (!(u.norm() > 1e-9) || !std::isfinite(u0) || !std::isfinite(u4)) return f;
  // Back to mm: s_mm(y) = s(y / scale) · scale keeps |∇s| ≈ 1.
  f.u0 = u0 * scale;
  f.u = u;
  f.u4 = u4 / scale;
  // An imaginary sphere (no real zero set) is not a surface.
  Eigen::Vector3d c;
  f.valid = is_plane(f) || squared_radius(f, c) > 0;
  return f;
}

}  // namespace ctmesh::pointcloud
