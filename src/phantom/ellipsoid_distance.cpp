#include "phantom/ellipsoid_distance.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace ctmesh::phantom::detail {
namespace {

// All routines work in the first octant with e0 >= e1 (>= e2) and y >= 0; the caller
// reflects and permutes. Bisection stops when the midpoint equals an end point, i.e. at
// full double precision (at most ~1100 halvings, typically ~60).
constexpr int kMaxBisections = 2000;

double robust_length2(double a, double b) {
  return std::hypot(a, b);
}
double robust_length3(double a, double b, double c) {
  return std::hypot(std::hypot(a, b), c);
}

double root2(double r0, double z0, double z1, double g) {
  const double n0 = r0 * z0;
  double s0 = z1 - 1.0;
  double s1 = g < 0.0 ? 0.0 : robust_length2(n0, z1) - 1.0;
  double s = 0.0;
  for (int i = 0; i < kMaxBisections; ++i) {
    s = 0.5 * (s0 + s1);
    if (s == s0 || s == s1) break;
    const double ratio0 = n0 / (s + r0);
    const double ratio1 = z1 / (s + 1.0);
    const double gs = ratio0 * ratio0 + ratio1 * ratio1 - 1.0;
    if (gs > 0.0) s0 = s;
    else if (gs < 0.0) s1 = s;
    else break;
  }
  return s;
}

double root3(double r0, double r1, double z0, double z1, double z2, double g) {
  const double n0 = r0 * z0;
  const double n1 = r1 * z1;
  double s0 = z2 - 1.0;
  double s1 = g < 0.0 ? 0.0 : robust_length3(n0, n1, z2) - 1.0;
  double s = 0.0;
  for (int i = 0; i < kMaxBisections; ++i) {
    s = 0.5 * (s0 + s1);
    if (s == s0 || s == s1) break;
    const double ratio0 = n0 / (s + r0);
    const double ratio1 = n1 / (s + r1);
    const double ratio2 = z2 / (s + 1.0);
    const double gs = ratio0 * ratio0 + ratio1 * ratio1 + ratio2 * ratio2 - 1.0;
    if (gs > 0.0) s0 = s;
    else if (gs < 0.0) s1 = s;
    else break;
  }
  return s;
}

// Ellipse e0 >= e1, query (y0, y1) >= 0; returns the foot point.
void ellipse_foot(double e0, double e1, double y0, double y1, double& x0, double& x1) {
  if (y1 > 0.0) {
    if (y0 > 0.0) {
      const double z0 = y0 / e0, z1 = y1 / e1;
      const double g = z0 * z0 + z1 * z1 - 1.0;
      if (g != 0.0) {
        const double r0 = (e0 / e1) * (e0 / e1);
        const double sbar = root2(r0, z0, z1, g);
        x0 = r0 * y0 / (sbar + r0);
        x1 = y1 / (sbar + 1.0);
      } else {
        x0 = y0;
        x1 = y1;
      }
    } else {
      x0 = 0.0;
      x1 = e1;
    }
  } else {
    const double numer0 = e0 * y0;
    const double denom0 = e0 * e0 - e1 * e1;
    if (numer0 < denom0) {
      const double xde0 = numer0 / denom0;
      x0 = e0 * xde0;
      x1 = e1 * std::sqrt(std::max(0.0, 1.0 - xde0 * xde0));
    } else {
      x0 = e0;
      x1 = 0.0;
    }
  }
}

// Ellipsoid e0 >= e1 >= e2, query y >= 0.
void ellipsoid_foot(const std::array<double, 3>& e, const std::array<double, 3>& y, std::array<double, 3>& x) {
  if (y[2] > 0.0) {
    if (y[1] > 0.0) {
      if (y[0] > 0.0) {
        const double z0 = y[0] / e[0], z1 = y[1] / e[1], z2 = y[2] / e[2];
        const double g = z0 * z0 + z1 * z1 + z2 * z2 - 1.0;
        if (g != 0.0) {
          const double r0 = (e[0] / e[2]) * (e[0] / e[2]);
          const double r1 = (e[1] / e[2]) * (e[1] / e[2]);
          const double sbar = root3(r0, r1, z0, z1, z2, g);
          x[0] = r0 * y[0] / (sbar + r0);
          x[1] = r1 * y[1] / (sbar + r1);
          x[2] = y[2] / (sbar + 1.0);
        } else {
          x = y;
        }
      } else {
        x[0] = 0.0;
        ellipse_foot(e[1], e[2], y[1], y[2], x[1], x[2]);
      }
    } else {
      if (y[0] > 0.0) {
        x[1] = 0.0;
        ellipse_foot(e[0], e[2], y[0], y[2], x[0], x[2]);
      } else {
        x[0] = 0.0;
        x[1] = 0.0;
        x[2] = e[2];
      }
    }
  } else {
    const double denom0 = e[0] * e[0] - e[2] * e[2];
    const double denom1 = e[1] * e[1] - e[2] * e[2];
    const double numer0 = e[0] * y[0];
    const double numer1 = e[1] * y[1];
    bool computed = false;
    if (numer0 < denom0 && numer1 < denom1) {
      const double xde0 = numer0 / denom0;
      const double xde1 = numer1 / denom1;
      const double discr = 1.0 - xde0 * xde0 - xde1 * xde1;
      if (discr > 0.0) {
        x[0] = e[0] * xde0;
        x[1] = e[1] * xde1;
        x[2] = e[2] * std::sqrt(discr);
        computed = true;
      }
    }
    if (!computed) {
      x[2] = 0.0;
      ellipse_foot(e[0], e[1], y[0], y[1], x[0], x[1]);
    }
  }
}

}  // namespace

Eigen::Vector3d closest_point_on_ellipsoid(const Eigen::Vector3d& semi_axes, const Eigen::Vector3d& q) {
  // Permute so that e[0] >= e[1] >= e[2]; reflect into the first octant.
  std::array<int, 3> perm{0, 1, 2};
  std::sort(perm.begin(), perm.end(), [&](int a, int b) { return semi_axes[a] > semi_axes[b]; });
  std::array<double, 3> e{}, y{}, x{};
  for (int i = 0; i < 3; ++i) {
    e[static_cast<std::size_t>(i)] = semi_axes[perm[static_cast<std::size_t>(i)]];
    y[static_cast<std::size_t>(i)] = std::abs(q[perm[static_cast<std::size_t>(i)]]);
  }
  // Equal semi-axes make the degenerate-case denominators vanish; nudge them apart by a
  // relative 1e-15 (far below any accuracy that matters here) to keep the branches valid.
  if (e[1] >= e[0]) e[1] = e[0] * (1.0 - 1e-15);
  if (e[2] >= e[1]) e[2] = e[1] * (1.0 - 1e-15);
  ellipsoid_foot(e, y, x);
  Eigen::Vector3d out;
  for (int i = 0; i < 3; ++i) {
    const int axis = perm[static_cast<std::size_t>(i)];
    out[axis] = std::copysign(x[static_cast<std::size_t>(i)], q[axis]);
  }
  return out;
}

}  // namespace ctmesh::phantom::detail
