// Analytic shapes of the phantoms: fields, closest points, exact measures, JSON.

#include "phantom/phantom.h"
#include "phantom/format.h"

#include "core/errors.h"
#include "phantom/ellipsoid_distance.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace ctmesh::phantom {
namespace {

using detail::kPi;
using detail::num;
using Vec3 = Eigen::Vector3d;

// ---- Vertebra geometry (scale 1, mm; x lateral, y posterior, z superior) ----------------
// Every primitive is an exact signed distance; the smooth minimum of 1-Lipschitz functions
// is 1-Lipschitz (its gradient is a convex combination of theirs), so the field is a
// distance bound with the exact inside/outside sign.
constexpr double kBodyRadius = 12.0, kBodyHalfHeight = 8.0, kBodyRounding = 2.0;
constexpr double kArchCenterY = 18.0, kArchMajor = 7.5, kArchMinor = 2.2;  // foramen inner radius 5.3
constexpr double kPlateCenterY = 32.5, kPlateCenterZ = -3.0, kPlateTiltDeg = -25.0;
constexpr double kPlateHalfX = 0.9, kPlateHalfY = 7.0, kPlateHalfZ = 3.5, kPlateRounding = 0.85;  // 1.8 mm thick
constexpr double kProcessRadius = 0.95;  // transverse processes 1.9 mm thick
const Vec3 kProcessRoot(7.0, 19.5, 0.5), kProcessTip(21.0, 23.0, 2.5);  // mirrored in x
constexpr double kBlendWidth = 1.0;      // smooth-minimum width k (max. fill k/4 = 0.25 mm)

// Reference measures at scale 1 (see reference_volume_method()); scale s multiplies them
// by s^3 and s^2. measure_surface(vertebra, 0.1): V(0.1) = 7963.39552, V(0.05) = 7963.62298,
// A(0.1) = 2840.66764, A(0.05) = 2840.79615; extrapolated below. Cross-check: the
// supersampled occupancy of make_phantom() at 0.1 mm voxels (8^3 subsamples) gives
// 7963.6986 mm^3 (a method sharing nothing but the field). On the sphere, torus and
// ellipsoid the same extrapolation is within 1e-6 of the closed forms.
constexpr double kVertebraVolumeMm3 = 7963.6988;
constexpr double kVertebraAreaMm2 = 2840.8390;

double smin(double a, double b, double k) {
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}

double sd_rounded_cylinder(const Vec3& q, double radius, double half_height, double rounding) {
  const double dx = std::hypot(q.x(), q.y()) - (radius - rounding);
  const double dz = std::abs(q.z()) - (half_height - rounding);
  return std::min(std::max(dx, dz), 0.0) + std::hypot(std::max(dx, 0.0), std::max(dz, 0.0)) - rounding;
}

double sd_torus(const Vec3& q, double major, double minor) {
  return std::hypot(std::hypot(q.x(), q.y()) - major, q.z()) - minor;
}

double sd_rounded_box(const Vec3& q, const Vec3& half, double rounding) {
  const Vec3 d = q.cwiseAbs() - (half - Vec3::Constant(rounding));
  return d.cwiseMax(0.0).norm() + std::min(d.maxCoeff(), 0.0) - rounding;
}

double sd_segment(const Vec3& q, const Vec3& a, const Vec3& b, double radius) {
  const Vec3 ab = b - a;
  const double t = std::clamp((q - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (q - (a + t * ab)).norm() - radius;
}

// smin(f, b) == f exactly when b >= f + k, so a primitive whose bounding-sphere distance
// (a lower bound of its SDF) is already >= f + k is skipped: same values, less work far
// from a part.
bool can_skip(double f, const Vec3& q, const Vec3& centre, double radius) {
  return (q - centre).norm() - radius >= f + kBlendWidth;
}

double vertebra_field(const Vec3& q_scaled, double scale) {
  const Vec3 q = q_scaled / scale;  // the scale-1 geometry; distances scale back below
  double f = sd_rounded_cylinder(q, kBodyRadius, kBodyHalfHeight, kBodyRounding);
  const Vec3 arch_centre(0.0, kArchCenterY, 0.0);
  if (!can_skip(f, q, arch_centre, kArchMajor + kArchMinor))
    f = smin(f, sd_torus(q - arch_centre, kArchMajor, kArchMinor), kBlendWidth);
  const Vec3 plate_centre(0.0, kPlateCenterY, kPlateCenterZ);
  if (!can_skip(f, q, plate_centre, Vec3(kPlateHalfX, kPlateHalfY, kPlateHalfZ).norm())) {
    const double c = std::cos(kPlateTiltDeg * kPi / 180.0), s = std::sin(kPlateTiltDeg * kPi / 180.0);
    const Vec3 d = q - plate_centre;
    // Plate frame: x, then y/z rotated by the tilt about x (inverse rotation applied).
    const Vec3 u(d.x(), c * d.y() + s * d.z(), -s * d.y() + c * d.z());
    f = smin(f, sd_rounded_box(u, Vec3(kPlateHalfX, kPlateHalfY, kPlateHalfZ), kPlateRounding), kBlendWidth);
  }
  for (double side : {-1.0, 1.0}) {
    const Vec3 a(side * kProcessRoot.x(), kProcessRoot.y(), kProcessRoot.z());
    const Vec3 b(side * kProcessTip.x(), kProcessTip.y(), kProcessTip.z());
    if (can_skip(f, q, 0.5 * (a + b), 0.5 * (b - a).norm() + kProcessRadius)) continue;
    f = smin(f, sd_segment(q, a, b, kProcessRadius), kBlendWidth);
  }
  return f * scale;
}

Eigen::AlignedBox3d vertebra_box(double scale) {
  Eigen::AlignedBox3d box;
  box.extend(Vec3(-kBodyRadius, -kBodyRadius, -kBodyHalfHeight));
  box.extend(Vec3(kBodyRadius, kBodyRadius, kBodyHalfHeight));
  const double ro = kArchMajor + kArchMinor;
  box.extend(Vec3(-ro, kArchCenterY - ro, -kArchMinor));
  box.extend(Vec3(ro, kArchCenterY + ro, kArchMinor));
  const double c = std::cos(kPlateTiltDeg * kPi / 180.0), s = std::sin(kPlateTiltDeg * kPi / 180.0);
  for (int corner = 0; corner < 8; ++corner) {
    const Vec3 u((corner & 1 ? 1 : -1) * kPlateHalfX, (corner & 2 ? 1 : -1) * kPlateHalfY,
                 (corner & 4 ? 1 : -1) * kPlateHalfZ);
    box.extend(Vec3(u.x(), c * u.y() - s * u.z(), s * u.y() + c * u.z()) + Vec3(0.0, kPlateCenterY, kPlateCenterZ));
  }
  for (double side : {-1.0, 1.0}) {
    for (const Vec3& p : {kProcessRoot, kProcessTip}) {
      const Vec3 m(side * p.x(), p.y(), p.z());
      box.extend(m - Vec3::Constant(kProcessRadius));
      box.extend(m + Vec3::Constant(kProcessRadius));
    }
  }
  // The smooth minimum adds material only where two fields are within k of each other and
  // lowers the field by at most k/4, so k/4 (plus slack) bounds the growth.
  const Vec3 grow = Vec3::Constant(kBlendWidth);
  return Eigen::AlignedBox3d((box.min() - grow) * scale, (box.max() + grow) * scale);
}

// ---- Vault: the points within h = thickness / 2 of the cap C = {m u : |u| = 1, angle(u, z) <= a}
// of the mid sphere m = outer - h. For q at polar angle theta, |q - m u|^2 = |q|^2 + m^2 -
// 2 m |q| cos(angle(q, u)) grows with the angle, so the nearest point of C is m q/|q| when
// theta <= a and else the rim point at q's azimuth. dist(q, C) - h is the exact SDF of the
// offset solid because h < m (the cap's reach is m, its rim's is unbounded).
struct VaultFrame {
  double mid = 0.0, half = 0.0, sin_a = 0.0, cos_a = 0.0;
};
VaultFrame vault_frame(const ShapeDims& d) {
  const double a = d.half_angle_deg * kPi / 180.0;
  return {d.outer_radius_mm - 0.5 * d.thickness_mm, 0.5 * d.thickness_mm, std::sin(a), std::cos(a)};
}
// Nearest point of the mid cap C to q.
Vec3 vault_cap_point(const Vec3& q, const VaultFrame& f) {
  const double r = q.norm();
  const double rho = std::hypot(q.x(), q.y());
  // theta <= a  <=>  (z, rho) lies on the cap side of the cone: z sin a >= ... -> rho cos a <= z sin a.
  if (r > 0.0 && rho * f.cos_a <= q.z() * f.sin_a) return q * (f.mid / r);
  if (r == 0.0) return Vec3(0.0, 0.0, f.mid);
  const double cx = rho > 0.0 ? q.x() / rho : 1.0, cy = rho > 0.0 ? q.y() / rho : 0.0;
  return Vec3(cx * f.mid * f.sin_a, cy * f.mid * f.sin_a, f.mid * f.cos_a);
}
double vault_field(const Vec3& q, const ShapeDims& d) {
  const VaultFrame f = vault_frame(d);
  return (q - vault_cap_point(q, f)).norm() - f.half;
}

void require_positive(double v, const char* field) {
  if (!(v > 0.0) || !std::isfinite(v))
    throw InvalidParameter(std::string("ShapeDims::") + field + " must be > 0 (got " + num(v) + ")");
}

}  // namespace

const char* to_string(ShapeKind kind) {
  switch (kind) {
    case ShapeKind::sphere: return "sphere";
    case ShapeKind::torus: return "torus";
    case ShapeKind::ellipsoid: return "ellipsoid";
    case ShapeKind::capsule: return "capsule";
    case ShapeKind::cylinder: return "cylinder";
    case ShapeKind::vertebra: return "vertebra";
    case ShapeKind::vault: return "vault";
  }
  return "unknown";
}

ShapeKind shape_kind_from_string(const std::string& name) {
  for (ShapeKind k : {ShapeKind::sphere, ShapeKind::torus, ShapeKind::ellipsoid, ShapeKind::capsule,
                      ShapeKind::cylinder, ShapeKind::vertebra, ShapeKind::vault})
    if (name == to_string(k)) return k;
  throw InvalidParameter("shape: unknown shape '" + name +
                         "' (expected sphere, torus, ellipsoid, capsule, cylinder, vertebra or vault)");
}

Shape::Shape() = default;

Shape Shape::make(ShapeKind kind, const ShapeDims& dims) {
  Shape s;
  s.kind_ = kind;
  s.dims_ = dims;
  switch (kind) {
    case ShapeKind::sphere: require_positive(dims.radius_mm, "radius_mm"); break;
    case ShapeKind::torus:
      require_positive(dims.major_radius_mm, "major_radius_mm");
      require_positive(dims.minor_radius_mm, "minor_radius_mm");
      if (!(dims.minor_radius_mm < dims.major_radius_mm))
        throw InvalidParameter("ShapeDims::minor_radius_mm must be < major_radius_mm (got " +
                               num(dims.minor_radius_mm) + " >= " + num(dims.major_radius_mm) + ")");
      break;
    case ShapeKind::ellipsoid:
      require_positive(dims.semi_axes_mm[0], "semi_axes_mm[0]");
      require_positive(dims.semi_axes_mm[1], "semi_axes_mm[1]");
      require_positive(dims.semi_axes_mm[2], "semi_axes_mm[2]");
      break;
    case ShapeKind::capsule:
    case ShapeKind::cylinder:
      require_positive(dims.radius_mm, "radius_mm");
      require_positive(dims.half_length_mm, "half_length_mm");
      break;
    case ShapeKind::vertebra: require_positive(dims.scale, "scale"); break;
    case ShapeKind::vault:
      require_positive(dims.outer_radius_mm, "outer_radius_mm");
      require_positive(dims.thickness_mm, "thickness_mm");
      if (!(dims.thickness_mm < dims.outer_radius_mm))
        throw InvalidParameter("ShapeDims::thickness_mm must be < outer_radius_mm (got " + num(dims.thickness_mm) +
                               " >= " + num(dims.outer_radius_mm) + ")");
      if (!(dims.half_angle_deg > 0.0 && dims.half_angle_deg <= 150.0))
        throw InvalidParameter("ShapeDims::half_angle_deg must be in (0, 150] (got " + num(dims.half_angle_deg) + ")");
      break;
  }
  return s;
}

Shape Shape::sphere(double radius_mm) {
  ShapeDims d;
  d.radius_mm = radius_mm;
  return make(ShapeKind::sphere, d);
}
Shape Shape::torus(double major_radius_mm, double minor_radius_mm) {
  ShapeDims d;
  d.major_radius_mm = major_radius_mm;
  d.minor_radius_mm = minor_radius_mm;
  return make(ShapeKind::torus, d);
}
Shape Shape::ellipsoid(double a_mm, double b_mm, double c_mm) {
  ShapeDims d;
  d.semi_axes_mm = {a_mm, b_mm, c_mm};
  return make(ShapeKind::ellipsoid, d);
}
Shape Shape::capsule(double radius_mm, double half_length_mm) {
  ShapeDims d;
  d.radius_mm = radius_mm;
  d.half_length_mm = half_length_mm;
  return make(ShapeKind::capsule, d);
}
Shape Shape::cylinder(double radius_mm, double half_length_mm) {
  ShapeDims d;
  d.radius_mm = radius_mm;
  d.half_length_mm = half_length_mm;
  return make(ShapeKind::cylinder, d);
}
Shape Shape::vault(double outer_radius_mm, double thickness_mm, double half_angle_deg) {
  ShapeDims d;
  d.outer_radius_mm = outer_radius_mm;
  d.thickness_mm = thickness_mm;
  d.half_angle_deg = half_angle_deg;
  return make(ShapeKind::vault, d);
}
Shape Shape::vertebra(double scale) {
  ShapeDims d;
  d.scale = scale;
  return make(ShapeKind::vertebra, d);
}

void Shape::set_pose(const Eigen::Matrix3d& rotation, const Eigen::Vector3d& translation_lps_mm) {
  const double orth = (rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).norm();
  if (!(orth < 1e-9) || !(rotation.determinant() > 0.0))
    throw InvalidParameter("Shape::set_pose: rotation is not a proper rotation (|R^T R - I| = " + num(orth) + ")");
  if (!translation_lps_mm.allFinite()) throw InvalidParameter("Shape::set_pose: translation is not finite");
  rotation_ = rotation;
  translation_ = translation_lps_mm;
}

double Shape::local_field(const Vec3& q) const {
  switch (kind_) {
    case ShapeKind::sphere: return q.norm() - dims_.radius_mm;
    case ShapeKind::torus: return sd_torus(q, dims_.major_radius_mm, dims_.minor_radius_mm);
    case ShapeKind::capsule: {
      const double h = dims_.half_length_mm;
      return sd_segment(q, Vec3(0, 0, -h), Vec3(0, 0, h), dims_.radius_mm);
    }
    case ShapeKind::cylinder: {
      const double dx = std::hypot(q.x(), q.y()) - dims_.radius_mm;
      const double dz = std::abs(q.z()) - dims_.half_length_mm;
      return std::min(std::max(dx, dz), 0.0) + std::hypot(std::max(dx, 0.0), std::max(dz, 0.0));
    }
    case ShapeKind::ellipsoid: {
      // Bound: with k = |q / e| the point lies on k*E; (k-1) e_min <= distance because
      // E + (k-1) e_min B is inside kE (E contains e_min B and is convex); same for k < 1.
      const Vec3 e(dims_.semi_axes_mm[0], dims_.semi_axes_mm[1], dims_.semi_axes_mm[2]);
      const double k = q.cwiseQuotient(e).norm();
      return (k - 1.0) * e.minCoeff();
    }
    case ShapeKind::vertebra: return vertebra_field(q, dims_.scale);
    case ShapeKind::vault: return vault_field(q, dims_);
  }
  return 0.0;
}

Vec3 Shape::local_gradient(const Vec3& q) const {
  // Central differences of the field: step 1e-6 mm keeps truncation (~1e-12) and rounding
  // (~1e-16 * |f| / 1e-6 ~ 1e-9 relative) errors far below what the tests resolve.
  const double h = 1e-6;
  Vec3 g;
  for (int a = 0; a < 3; ++a) {
    Vec3 qp = q, qm = q;
    qp[a] += h;
    qm[a] -= h;
    g[a] = (local_field(qp) - local_field(qm)) / (2.0 * h);
  }
  return g;
}

Vec3 Shape::local_closest(const Vec3& q) const {
  switch (kind_) {
    case ShapeKind::sphere: {
      const double n = q.norm();
      return n > 0.0 ? Vec3(q * (dims_.radius_mm / n)) : Vec3(0.0, 0.0, dims_.radius_mm);
    }
    case ShapeKind::torus: {
      const double rho = std::hypot(q.x(), q.y());
      const Vec3 dir = rho > 0.0 ? Vec3(q.x() / rho, q.y() / rho, 0.0) : Vec3(1.0, 0.0, 0.0);
      const Vec3 c = dir * dims_.major_radius_mm;
      const Vec3 v = q - c;
      const double n = v.norm();
      return c + (n > 0.0 ? Vec3(v / n) : dir) * dims_.minor_radius_mm;
    }
    case ShapeKind::capsule: {
      const double h = dims_.half_length_mm;
      const Vec3 c(0.0, 0.0, std::clamp(q.z(), -h, h));
      const Vec3 v = q - c;
      const double n = v.norm();
      return c + (n > 0.0 ? Vec3(v / n) : Vec3(1.0, 0.0, 0.0)) * dims_.radius_mm;
    }
    case ShapeKind::cylinder: {
      const double r = dims_.radius_mm, h = dims_.half_length_mm;
      const double rho = std::hypot(q.x(), q.y());
      const double cx = rho > 0.0 ? q.x() / rho : 1.0, cy = rho > 0.0 ? q.y() / rho : 0.0;
      if (rho <= r && std::abs(q.z()) <= h) {
        // Inside: the nearer of the side and the nearer cap.
        const double to_side = r - rho, to_cap = h - std::abs(q.z());
        if (to_side < to_cap) return Vec3(cx * r, cy * r, q.z());
        return Vec3(q.x(), q.y(), std::copysign(h, q.z() == 0.0 ? 1.0 : q.z()));
      }
      const double rc = std::min(rho, r);
      return Vec3(cx * rc, cy * rc, std::clamp(q.z(), -h, h));
    }
    case ShapeKind::ellipsoid: {
      const Vec3 e(dims_.semi_axes_mm[0], dims_.semi_axes_mm[1], dims_.semi_axes_mm[2]);
      return detail::closest_point_on_ellipsoid(e, q);
    }
    case ShapeKind::vault: {
      const VaultFrame f = vault_frame(dims_);
      const Vec3 c = vault_cap_point(q, f);
      const Vec3 v = q - c;
      const double n = v.norm();
      // On the mid cap itself either side is nearest; take the outer one.
      const Vec3 dir = n > 0.0 ? Vec3(v / n) : Vec3(c / c.norm());
      return c + f.half * dir;
    }
    case ShapeKind::vertebra: {
      // Foot point of a smooth implicit surface: Newton projection along the gradient onto
      // f = 0, then repeatedly move by the tangential part of (q - s) and project again,
      // until q - s is parallel to the normal. Steps are halved when they do not reduce
      // |q - s| (needed deep inside thin parts, where the iteration map is not contracting).
      auto project = [this](Vec3 x) {
        for (int it = 0; it < 60; ++it) {
          const double f = local_field(x);
          if (std::abs(f) < 1e-13) break;
          const Vec3 g = local_gradient(x);
          const double gg = g.squaredNorm();
          if (!(gg > 1e-24)) break;
          x -= (f / gg) * g;
        }
        return x;
      };
      Vec3 s = project(q);
      double best = (q - s).norm();
      double step = 1.0;
      for (int it = 0; it < 400; ++it) {
        const Vec3 n = local_gradient(s).normalized();
        const Vec3 v = q - s;
        const Vec3 t = v - v.dot(n) * n;
        if (t.norm() < 1e-12 * std::max(1.0, v.norm())) break;
        const Vec3 cand = project(s + step * t);
        const double d = (q - cand).norm();
        if (d <= best + 1e-15) {
          s = cand;
          best = d;
          step = std::min(1.0, step * 2.0);
        } else {
          step *= 0.5;
          if (step < 1e-6) break;
        }
      }
      return s;
    }
  }
  return q;
}

double Shape::signed_distance_mm(const Vec3& p) const {
  const Vec3 q = to_local(p);
  switch (kind_) {
    case ShapeKind::sphere:
    case ShapeKind::torus:
    case ShapeKind::capsule:
    case ShapeKind::cylinder:
    case ShapeKind::vault: return local_field(q);
    case ShapeKind::ellipsoid:
    case ShapeKind::vertebra: {
      const double d = (q - local_closest(q)).norm();
      return local_field(q) < 0.0 ? -d : d;
    }
  }
  return 0.0;
}

double Shape::distance_to_surface_mm(const Vec3& p) const { return std::abs(signed_distance_mm(p)); }

double Shape::distance_bound_mm(const Vec3& p) const { return local_field(to_local(p)); }

bool Shape::inside(const Vec3& p) const {
  const Vec3 q = to_local(p);
  if (kind_ == ShapeKind::ellipsoid) {
    const Vec3 e(dims_.semi_axes_mm[0], dims_.semi_axes_mm[1], dims_.semi_axes_mm[2]);
    return q.cwiseQuotient(e).squaredNorm() < 1.0;
  }
  return local_field(q) < 0.0;
}

Vec3 Shape::closest_point(const Vec3& p) const { return to_lps(local_closest(to_local(p))); }

Vec3 Shape::normal(const Vec3& p) const {
  const Vec3 q = to_local(p);
  Vec3 n_local;
  if (kind_ == ShapeKind::vertebra) {
    n_local = local_gradient(q);
  } else if (kind_ == ShapeKind::ellipsoid) {
    const Vec3 e(dims_.semi_axes_mm[0], dims_.semi_axes_mm[1], dims_.semi_axes_mm[2]);
    const Vec3 x = local_closest(q);
    n_local = x.cwiseQuotient(e.cwiseProduct(e));  // gradient of the implicit quadric at the foot
  } else {
    const Vec3 c = local_closest(q);
    const Vec3 v = q - c;
    const double n = v.norm();
    if (n > 1e-7) n_local = local_field(q) < 0.0 ? Vec3(-v) : v;
    else n_local = local_gradient(q);
  }
  const double len = n_local.norm();
  return len > 0.0 ? Vec3(rotation_ * (n_local / len)) : Vec3(rotation_.col(2));
}

Eigen::AlignedBox3d Shape::bounding_box_local() const {
  switch (kind_) {
    case ShapeKind::sphere: {
      const double r = dims_.radius_mm;
      return {Vec3::Constant(-r), Vec3::Constant(r)};
    }
    case ShapeKind::torus: {
      const double ro = dims_.major_radius_mm + dims_.minor_radius_mm, r = dims_.minor_radius_mm;
      return {Vec3(-ro, -ro, -r), Vec3(ro, ro, r)};
    }
    case ShapeKind::ellipsoid: {
      const Vec3 e(dims_.semi_axes_mm[0], dims_.semi_axes_mm[1], dims_.semi_axes_mm[2]);
      return {-e, e};
    }
    case ShapeKind::capsule: {
      const double r = dims_.radius_mm, h = dims_.half_length_mm + r;
      return {Vec3(-r, -r, -h), Vec3(r, r, h)};
    }
    case ShapeKind::cylinder: {
      const double r = dims_.radius_mm, h = dims_.half_length_mm;
      return {Vec3(-r, -r, -h), Vec3(r, r, h)};
    }
    case ShapeKind::vertebra: return vertebra_box(dims_.scale);
    case ShapeKind::vault: {
      const VaultFrame f = vault_frame(dims_);
      const double outer = dims_.outer_radius_mm;
      // Rim circle at height m cos a and radius m sin a, swept by radius h; the shell reaches
      // z = outer at the pole and its widest radius outer at the equator if a >= 90 deg.
      const double rho_max = dims_.half_angle_deg >= 90.0 ? outer : f.mid * f.sin_a + f.half;
      return {Vec3(-rho_max, -rho_max, f.mid * f.cos_a - f.half), Vec3(rho_max, rho_max, outer)};
    }
  }
  return {};
}

Eigen::AlignedBox3d Shape::bounding_box_lps() const {
  const Eigen::AlignedBox3d local = bounding_box_local();
  Eigen::AlignedBox3d box;
  for (int c = 0; c < 8; ++c) {
    const Vec3 corner((c & 1) ? local.max().x() : local.min().x(), (c & 2) ? local.max().y() : local.min().y(),
                      (c & 4) ? local.max().z() : local.min().z());
    box.extend(to_lps(corner));
  }
  return box;
}

double Shape::exact_volume_mm3() const {
  switch (kind_) {
    case ShapeKind::sphere: return 4.0 / 3.0 * kPi * std::pow(dims_.radius_mm, 3);
    case ShapeKind::torus:
      return 2.0 * kPi * kPi * dims_.major_radius_mm * dims_.minor_radius_mm * dims_.minor_radius_mm;
    case ShapeKind::ellipsoid:
      return 4.0 / 3.0 * kPi * dims_.semi_axes_mm[0] * dims_.semi_axes_mm[1] * dims_.semi_axes_mm[2];
    case ShapeKind::capsule: {
      const double r = dims_.radius_mm;
      return kPi * r * r * 2.0 * dims_.half_length_mm + 4.0 / 3.0 * kPi * r * r * r;
    }
    case ShapeKind::cylinder: return kPi * dims_.radius_mm * dims_.radius_mm * 2.0 * dims_.half_length_mm;
    case ShapeKind::vertebra: return kVertebraVolumeMm3 * std::pow(dims_.scale, 3);
    case ShapeKind::vault: {
      // Shell sector between the spheres inside the cone, plus the rim: a half disc of radius h
      // (centroid 4h / (3 pi) from the rim point along e_theta) revolved about z (Pappus).
      const VaultFrame f = vault_frame(dims_);
      const double ro = dims_.outer_radius_mm, ri = ro - dims_.thickness_mm, h = f.half;
      const double shell = 2.0 * kPi * (1.0 - f.cos_a) * (ro * ro * ro - ri * ri * ri) / 3.0;
      const double rim = 0.5 * kPi * h * h * 2.0 * kPi * (f.mid * f.sin_a + 4.0 * h / (3.0 * kPi) * f.cos_a);
      return shell + rim;
    }
  }
  return 0.0;
}

double Shape::exact_area_mm2() const {
  switch (kind_) {
    case ShapeKind::sphere: return 4.0 * kPi * dims_.radius_mm * dims_.radius_mm;
    case ShapeKind::torus: return 4.0 * kPi * kPi * dims_.major_radius_mm * dims_.minor_radius_mm;
    case ShapeKind::ellipsoid: {
      std::array<double, 3> e = dims_.semi_axes_mm;
      std::sort(e.begin(), e.end(), std::greater<double>());
      const double a = e[0], b = e[1], c = e[2];
      if (a - c <= 1e-12 * a) return 4.0 * kPi * a * a;
      // Legendre: S = 2 pi c^2 + 2 pi a b / sin(phi) * (E(phi, k) sin^2 phi + F(phi, k) cos^2 phi),
      // cos(phi) = c / a, k^2 = a^2 (b^2 - c^2) / (b^2 (a^2 - c^2)); libstdc++'s C++17
      // std::ellint_1 / std::ellint_2 take the modulus k and the amplitude phi.
      const double phi = std::acos(c / a);
      const double k = std::sqrt(std::clamp(a * a * (b * b - c * c) / (b * b * (a * a - c * c)), 0.0, 1.0));
      const double s = std::sin(phi), co = std::cos(phi);
      return 2.0 * kPi * c * c +
             2.0 * kPi * a * b / s * (std::ellint_2(k, phi) * s * s + std::ellint_1(k, phi) * co * co);
    }
    case ShapeKind::capsule: {
      const double r = dims_.radius_mm;
      return 2.0 * kPi * r * 2.0 * dims_.half_length_mm + 4.0 * kPi * r * r;
    }
    case ShapeKind::cylinder: {
      const double r = dims_.radius_mm;
      return 2.0 * kPi * r * 2.0 * dims_.half_length_mm + 2.0 * kPi * r * r;
    }
    case ShapeKind::vertebra: return kVertebraAreaMm2 * dims_.scale * dims_.scale;
    case ShapeKind::vault: {
      // Outer and inner caps, plus the rim: a half circle of length pi h (centroid 2h / pi from
      // the rim point along e_theta) revolved about z (Pappus).
      const VaultFrame f = vault_frame(dims_);
      const double ro = dims_.outer_radius_mm, ri = ro - dims_.thickness_mm, h = f.half;
      const double caps = 2.0 * kPi * (1.0 - f.cos_a) * (ro * ro + ri * ri);
      const double rim = kPi * h * 2.0 * kPi * (f.mid * f.sin_a + 2.0 * h / kPi * f.cos_a);
      return caps + rim;
    }
  }
  return 0.0;
}

std::string Shape::reference_volume_method() const {
  switch (kind_) {
    case ShapeKind::ellipsoid:
      return "closed form; area by Legendre's formula with incomplete elliptic integrals (std::ellint_1/2)";
    case ShapeKind::vertebra:
      return "numerical: marching tetrahedra on the smooth-union field with vertices root-found onto the "
             "surface, divergence-theorem volume, Richardson extrapolation of steps 0.1 and 0.05 mm; estimated relative error < 1e-5 "
             "(ctmesh phantom --measure-reference recomputes it)";
    default: return "closed form";
  }
}

int Shape::genus() const {
  return (kind_ == ShapeKind::torus || kind_ == ShapeKind::vertebra) ? 1 : 0;
}

nlohmann::json Shape::to_json() const {
  nlohmann::json dims;
  switch (kind_) {
    case ShapeKind::sphere: dims["radius_mm"] = dims_.radius_mm; break;
    case ShapeKind::torus:
      dims["major_radius_mm"] = dims_.major_radius_mm;
      dims["minor_radius_mm"] = dims_.minor_radius_mm;
      break;
    case ShapeKind::ellipsoid: dims["semi_axes_mm"] = dims_.semi_axes_mm; break;
    case ShapeKind::capsule:
    case ShapeKind::cylinder:
      dims["radius_mm"] = dims_.radius_mm;
      dims["half_length_mm"] = dims_.half_length_mm;
      break;
    case ShapeKind::vertebra: dims["scale"] = dims_.scale; break;
    case ShapeKind::vault:
      dims["outer_radius_mm"] = dims_.outer_radius_mm;
      dims["thickness_mm"] = dims_.thickness_mm;
      dims["half_angle_deg"] = dims_.half_angle_deg;
      break;
  }
  nlohmann::json rot = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) rot.push_back({rotation_(r, 0), rotation_(r, 1), rotation_(r, 2)});
  const Eigen::AngleAxisd aa(rotation_);
  nlohmann::json j;
  j["shape"] = name();
  j["dims"] = dims;
  j["pose"] = {{"rotation", rot},
               {"translation_lps_mm", {translation_.x(), translation_.y(), translation_.z()}},
               {"axis", {aa.axis().x(), aa.axis().y(), aa.axis().z()}},
               {"angle_deg", aa.angle() * 180.0 / kPi},
               {"convention", "p_lps = rotation * p_local + translation_lps_mm; local symmetry axis = z"}};
  j["exact_volume_mm3"] = exact_volume_mm3();
  j["exact_area_mm2"] = exact_area_mm2();
  j["measures_method"] = reference_volume_method();
  j["genus"] = genus();
  j["components"] = 1;
  const Eigen::AlignedBox3d box = bounding_box_lps();
  j["bounding_box_lps_mm"] = {{"min", {box.min().x(), box.min().y(), box.min().z()}},
                              {"max", {box.max().x(), box.max().y(), box.max().z()}}};
  return j;
}

Shape Shape::from_json(const nlohmann::json& j) {
  try {
    const ShapeKind kind = shape_kind_from_string(j.at("shape").get<std::string>());
    const nlohmann::json& d = j.at("dims");
    ShapeDims dims;
    if (d.contains("radius_mm")) dims.radius_mm = d.at("radius_mm").get<double>();
    if (d.contains("major_radius_mm")) dims.major_radius_mm = d.at("major_radius_mm").get<double>();
    if (d.contains("minor_radius_mm")) dims.minor_radius_mm = d.at("minor_radius_mm").get<double>();
    if (d.contains("semi_axes_mm")) dims.semi_axes_mm = d.at("semi_axes_mm").get<std::array<double, 3>>();
    if (d.contains("half_length_mm")) dims.half_length_mm = d.at("half_length_mm").get<double>();
    if (d.contains("scale")) dims.scale = d.at("scale").get<double>();
    if (d.contains("outer_radius_mm")) dims.outer_radius_mm = d.at("outer_radius_mm").get<double>();
    if (d.contains("thickness_mm")) dims.thickness_mm = d.at("thickness_mm").get<double>();
    if (d.contains("half_angle_deg")) dims.half_angle_deg = d.at("half_angle_deg").get<double>();
    Shape s = make(kind, dims);
    const nlohmann::json& pose = j.at("pose");
    Eigen::Matrix3d r;
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 3; ++col)
        r(row, col) = pose.at("rotation").at(static_cast<std::size_t>(row)).at(static_cast<std::size_t>(col)).get<double>();
    const auto t = pose.at("translation_lps_mm").get<std::array<double, 3>>();
    s.set_pose(r, Vec3(t[0], t[1], t[2]));
    return s;
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(std::string("phantom truth: malformed shape JSON: ") + e.what());
  } catch (const InvalidParameter& e) {
    throw InvalidInput(std::string("phantom truth: ") + e.what());
  }
}

Shape shape_from_json(const nlohmann::json& j) {
  if (j.contains("truth")) return Shape::from_json(j.at("truth"));
  return Shape::from_json(j);
}

}  // namespace ctmesh::phantom
