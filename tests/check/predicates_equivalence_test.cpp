// The adaptive predicates (check/predicates.cpp) against the evaluation they replaced: the same
// sign on millions of random, near-degenerate and exactly degenerate inputs. The reference below
// is predicates.cpp as of commit 4055c59 (a stage-A filter, then the full expansion evaluation
// on every undecided input), copied verbatim; like predicates.cpp this file is compiled with
// -ffp-contract=off (CMakeLists), which the error-free transformations need.
#include "check/predicates.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <random>
#include <utility>

using Eigen::Vector3d;

namespace reference {
namespace {

constexpr double kEps = 1.1102230246251565e-16;  // 2^-53, half an ulp of 1
constexpr double kO3dErrBound = (7.0 + 56.0 * kEps) * kEps;
constexpr double kCcwErrBound = (3.0 + 16.0 * kEps) * kEps;

inline void two_sum(double a, double b, double& x, double& y) {
  x = a + b;
  const double bv = x - a, av = x - bv;
  y = (a - av) + (b - bv);
}
inline void fast_two_sum(double a, double b, double& x, double& y) {  // |a| >= |b|
  x = a + b;
  y = b - (x - a);
}
inline void two_diff(double a, double b, double& x, double& y) {
  x = a - b;
  const double bv = a - x, av = x + bv;
  y = (a - av) + (bv - b);
}
inline void two_product(double a, double b, double& x, double& y) {
  x = a * b;
  y = std::fma(a, b, -x);
}

// Expansions: arrays of non-overlapping doubles in increasing magnitude (Shewchuk 1997),
// zero components eliminated. Returns the output length.
int grow(int n, const double* e, double b, double* h) {
  double q = b;
  int k = 0;
  for (int i = 0; i < n; ++i) {
    double qn, hh;
    two_sum(q, e[i], qn, hh);
    q = qn;
    if (hh != 0.0) h[k++] = hh;
  }
  if (q != 0.0 || k == 0) h[k++] = q;
  return k;
}

// h = e + f (h must not alias e or f; size >= n + m).
int sum(int n, const double* e, int m, const double* f, double* h, double* scratch) {
  int len = n;
  double* cur = h;
  double* other = scratch;
  for (int i = 0; i < n; ++i) cur[i] = e[i];
  for (int j = 0; j < m; ++j) {
    len = grow(len, cur, f[j], other);
    std::swap(cur, other);
  }
  if (cur != h)
    for (int i = 0; i < len; ++i) h[i] = cur[i];
  return len;
}

int scale(int n, const double* e, double b, double* h) {
  double q, hh;
  two_product(e[0], b, q, hh);
  int k = 0;
  if (hh != 0.0) h[k++] = hh;
  for (int i = 1; i < n; ++i) {
    double p1, p0, s;
    two_product(e[i], b, p1, p0);
    two_sum(q, p0, s, hh);
    if (hh != 0.0) h[k++] = hh;
    fast_two_sum(p1, s, q, hh);
    if (hh != 0.0) h[k++] = hh;
  }
  if (q != 0.0 || k == 0) h[k++] = q;
  return k;
}

// h = e * f; size >= 2 n m.
int product(int n, const double* e, int m, const double* f, double* h) {
  std::array<double, 256> t{}, acc{}, tmp{};
  int len = 0;
  for (int j = 0; j < m; ++j) {
    const int tl = scale(n, e, f[j], t.data());
    if (len == 0) {
      for (int i = 0; i < tl; ++i) acc[i] = t[i];
      len = tl;
    } else {
      std::array<double, 256> out{};
      len = sum(len, acc.data(), tl, t.data(), out.data(), tmp.data());
      acc = out;
    }
  }
  for (int i = 0; i < len; ++i) h[i] = acc[i];
  return len;
}

int negate(int n, double* e) {
  for (int i = 0; i < n; ++i) e[i] = -e[i];
  return n;
}

int sign_of(int n, const double* e) {
  const double top = e[n - 1];
  return top > 0 ? 1 : (top < 0 ? -1 : 0);
}

struct Two {
  double v[2];
  int n;
};
Two diff(double a, double b) {
  Two t;
  double x, y;
  two_diff(a, b, x, y);
  if (y != 0.0) {
    t.v[0] = y;
    t.v[1] = x;
    t.n = 2;
  } else {
    t.v[0] = x;
    t.n = 1;
  }
  return t;
}

// (p·q − r·s) for 2-term expansions; size <= 16.
int cross_term(const Two& p, const Two& q, const Two& r, const Two& s, double* h) {
  double m1[8], m2[8], scratch[32];
  const int n1 = product(p.n, p.v, q.n, q.v, m1);
  const int n2 = negate(product(r.n, r.v, s.n, s.v, m2), m2);
  return sum(n1, m1, n2, m2, h, scratch);
}

int orient3d_exact(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                   const Eigen::Vector3d& d) {
  const Two adx = diff(a.x(), d.x()), ady = diff(a.y(), d.y()), adz = diff(a.z(), d.z());
  const Two bdx = diff(b.x(), d.x()), bdy = diff(b.y(), d.y()), bdz = diff(b.z(), d.z());
  const Two cdx = diff(c.x(), d.x()), cdy = diff(c.y(), d.y()), cdz = diff(c.z(), d.z());
  double c1[16], c2[16], c3[16];
  const int n1 = cross_term(bdx, cdy, cdx, bdy, c1);  // bdx cdy − cdx bdy
  const int n2 = cross_term(cdx, ady, adx, cdy, c2);  // cdx ady − adx cdy
  const int n3 = cross_term(adx, bdy, bdx, ady, c3);  // adx bdy − bdx ady
  double t1[64], t2[64], t3[64], s12[128], all[192], scratch[192];
  const int l1 = product(n1, c1, adz.n, adz.v, t1);
  const int l2 = product(n2, c2, bdz.n, bdz.v, t2);
  const int l3 = product(n3, c3, cdz.n, cdz.v, t3);
  const int l12 = sum(l1, t1, l2, t2, s12, scratch);
  const int l = sum(l12, s12, l3, t3, all, scratch);
  return sign_of(l, all);
}

int orient2d_exact(double ax, double ay, double bx, double by, double cx, double cy) {
  double h[16];
  const int n = cross_term(diff(ax, cx), diff(by, cy), diff(ay, cy), diff(bx, cx), h);
  return sign_of(n, h);
}

}  // namespace

int orient3d(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c, const Eigen::Vector3d& d) {
  const double adx = a.x() - d.x(), bdx = b.x() - d.x(), cdx = c.x() - d.x();
  const double ady = a.y() - d.y(), bdy = b.y() - d.y(), cdy = c.y() - d.y();
  const double adz = a.z() - d.z(), bdz = b.z() - d.z(), cdz = c.z() - d.z();
  const double bdxcdy = bdx * cdy, cdxbdy = cdx * bdy;
  const double cdxady = cdx * ady, adxcdy = adx * cdy;
  const double adxbdy = adx * bdy, bdxady = bdx * ady;
  const double det = adz * (bdxcdy - cdxbdy) + bdz * (cdxady - adxcdy) + cdz * (adxbdy - bdxady);
  const double permanent = (std::fabs(bdxcdy) + std::fabs(cdxbdy)) * std::fabs(adz) +
                           (std::fabs(cdxady) + std::fabs(adxcdy)) * std::fabs(bdz) +
                           (std::fabs(adxbdy) + std::fabs(bdxady)) * std::fabs(cdz);
  const double bound = kO3dErrBound * permanent;
  if (det > bound) return 1;
  if (-det > bound) return -1;
  return orient3d_exact(a, b, c, d);
}

int orient2d(double ax, double ay, double bx, double by, double cx, double cy) {
  const double left = (ax - cx) * (by - cy), right = (ay - cy) * (bx - cx);
  const double det = left - right;
  const double bound = kCcwErrBound * (std::fabs(left) + std::fabs(right));
  if (det > bound) return 1;
  if (-det > bound) return -1;
  return orient2d_exact(ax, ay, bx, by, cx, cy);
}

}  // namespace reference

namespace {

using ctmesh::check::orient2d;
using ctmesh::check::orient3d;

constexpr double kEps = 1.1102230246251565e-16;

// True when the stage-A filter of both implementations cannot decide: the input reaches the
// adaptive stages. Counted so that each test shows it exercised them.
bool undecided3(const Vector3d& a, const Vector3d& b, const Vector3d& c, const Vector3d& d) {
  const Vector3d ad = a - d, bd = b - d, cd = c - d;
  const double p1 = bd.x() * cd.y(), p2 = cd.x() * bd.y(), p3 = cd.x() * ad.y(), p4 = ad.x() * cd.y(),
               p5 = ad.x() * bd.y(), p6 = bd.x() * ad.y();
  const double det = ad.z() * (p1 - p2) + bd.z() * (p3 - p4) + cd.z() * (p5 - p6);
  const double perm = (std::fabs(p1) + std::fabs(p2)) * std::fabs(ad.z()) +
                      (std::fabs(p3) + std::fabs(p4)) * std::fabs(bd.z()) +
                      (std::fabs(p5) + std::fabs(p6)) * std::fabs(cd.z());
  return std::fabs(det) <= (7.0 + 56.0 * kEps) * kEps * perm;
}

struct Tally {
  long cases = 0, undecided = 0, zero = 0, pos = 0, neg = 0, mismatches = 0;
  void print(const char* name) const {
    std::printf("%s: %ld cases, %ld past the filter, signs +%ld -%ld 0:%ld, %ld mismatches\n", name, cases,
                undecided, pos, neg, zero, mismatches);
  }
};

// Compares on the four choices of the point playing d (each changes the differences, hence
// the tails and the stage that decides).
void compare3(const Vector3d& a, const Vector3d& b, const Vector3d& c, const Vector3d& d, Tally& t) {
  const Vector3d* p[4] = {&a, &b, &c, &d};
  for (int r = 0; r < 4; ++r) {
    const Vector3d &w = *p[r], &x = *p[(r + 1) % 4], &y = *p[(r + 2) % 4], &z = *p[(r + 3) % 4];
    const int got = orient3d(w, x, y, z), want = reference::orient3d(w, x, y, z);
    ++t.cases;
    t.undecided += undecided3(w, x, y, z);
    t.zero += want == 0;
    t.pos += want > 0;
    t.neg += want < 0;
    if (got != want && ++t.mismatches <= 5)
      ADD_FAILURE() << "orient3d(" << w.transpose() << " | " << x.transpose() << " | " << y.transpose() << " | "
                    << z.transpose() << ") = " << got << ", reference " << want;
  }
}

void compare2(double ax, double ay, double bx, double by, double cx, double cy, Tally& t) {
  const double v[3][2] = {{ax, ay}, {bx, by}, {cx, cy}};
  for (int r = 0; r < 3; ++r) {
    const double* p = v[r];
    const double* q = v[(r + 1) % 3];
    const double* s = v[(r + 2) % 3];
    const int got = orient2d(p[0], p[1], q[0], q[1], s[0], s[1]);
    const int want = reference::orient2d(p[0], p[1], q[0], q[1], s[0], s[1]);
    const double l = (p[0] - s[0]) * (q[1] - s[1]), rr = (p[1] - s[1]) * (q[0] - s[0]);
    ++t.cases;
    t.undecided += std::fabs(l - rr) <= (3.0 + 16.0 * kEps) * kEps * (std::fabs(l) + std::fabs(rr));
    t.zero += want == 0;
    t.pos += want > 0;
    t.neg += want < 0;
    if (got != want && ++t.mismatches <= 5)
      ADD_FAILURE() << "orient2d(" << p[0] << ", " << p[1] << ", " << q[0] << ", " << q[1] << ", " << s[0] << ", "
                    << s[1] << ") = " << got << ", reference " << want;
  }
}

// A double with a random number of significant bits (1..53) and a random binary exponent in
// [lo, hi]: mixes exactly and inexactly subtracting pairs.
double random_bits(std::mt19937_64& rng, int lo, int hi) {
  const int bits = std::uniform_int_distribution<int>(1, 53)(rng);
  const long long m = static_cast<long long>(rng() >> (64 - bits)) | 1;
  const int e = std::uniform_int_distribution<int>(lo, hi)(rng);
  return (rng() & 1 ? -1.0 : 1.0) * std::ldexp(static_cast<double>(m), e - bits);
}

Vector3d nudge(const Vector3d& p, std::mt19937_64& rng) {  // 0..2 ulps in one coordinate
  Vector3d q = p;
  const int k = static_cast<int>(rng() % 3);
  const int steps = static_cast<int>(rng() % 5) - 2;
  for (int s = 0; s < std::abs(steps); ++s) q[k] = std::nextafter(q[k], steps > 0 ? INFINITY : -INFINITY);
  return q;
}

}  // namespace

TEST(PredicatesEquivalence, Orient3dRandom) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> mm(-300.0, 300.0);
  Tally t;
  for (int i = 0; i < 500000; ++i) {
    const Vector3d a(mm(rng), mm(rng), mm(rng)), b(mm(rng), mm(rng), mm(rng)), c(mm(rng), mm(rng), mm(rng)),
        d(mm(rng), mm(rng), mm(rng));
    compare3(a, b, c, d, t);
  }
  t.print("orient3d random");
  EXPECT_EQ(t.mismatches, 0);
}

TEST(PredicatesEquivalence, Orient3dFloatRoundedCoplanarAndNudged) {
  // d = a + s (b − a) + t (c − a) rounded (to double, or to float as in PLY files, or on a
  // voxel-like grid with one interpolated coordinate as in marching cubes), then moved by
  // 0..2 ulps (on half of them): about 40 % of the cases are past the filter.
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> mm(-300.0, 300.0), w(-1.5, 2.5), unit(0.0, 1.0);
  Tally t;
  for (int i = 0; i < 400000; ++i) {
    Vector3d a, b, c;
    const int kind = i % 4;
    if (kind == 3) {  // marching-cubes-like: grid vertices with one fractional coordinate
      auto grid = [&] {
        Vector3d p(std::floor(mm(rng) / 8), std::floor(mm(rng) / 8), std::floor(mm(rng) / 8));
        p[rng() % 3] += static_cast<float>(unit(rng));
        return Vector3d(p * 0.78125);
      };
      a = grid();
      b = a + Vector3d(static_cast<double>(rng() % 3), static_cast<double>(rng() % 3), 0.0) * 0.78125;
      c = a + Vector3d(0.0, static_cast<double>(rng() % 3), static_cast<double>(rng() % 3)) * 0.78125;
    } else {
      a = Vector3d(mm(rng), mm(rng), mm(rng));
      b = a + Vector3d(mm(rng), mm(rng), mm(rng)) * std::ldexp(1.0, -static_cast<int>(rng() % 20));
      c = a + Vector3d(mm(rng), mm(rng), mm(rng)) * std::ldexp(1.0, -static_cast<int>(rng() % 20));
    }
    Vector3d d = a + w(rng) * (b - a) + w(rng) * (c - a);
    if (kind >= 2) {
      a = a.cast<float>().cast<double>();
      b = b.cast<float>().cast<double>();
      c = c.cast<float>().cast<double>();
      d = d.cast<float>().cast<double>();
    }
    if (i % 8 >= 4) d = nudge(d, rng);
    compare3(a, b, c, d, t);
  }
  t.print("orient3d rounded coplanar");
  EXPECT_EQ(t.mismatches, 0);
  EXPECT_GT(t.undecided, t.cases / 3);
  EXPECT_GT(t.zero, 0);
  EXPECT_GT(t.pos, 0);
  EXPECT_GT(t.neg, 0);
}

TEST(PredicatesEquivalence, Orient3dExactlyDegenerate) {
  // Exactly coplanar and collinear configurations: integer lattice points on a lattice plane
  // (scaled by a power of two and shifted by a dyadic offset, which keeps them exact), points
  // on the planes z = x and z = x + y with coordinates of mixed magnitude (inexact
  // differences: stages C and D), collinear triples, repeated points; and each of them moved
  // by one ulp.
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<long long> small(-50, 50), big(-(1LL << 24), 1LL << 24);
  Tally t;
  for (int i = 0; i < 300000; ++i) {
    Vector3d p[4];
    const int kind = i % 6;
    if (kind <= 1) {  // lattice plane
      auto& r = kind == 0 ? small : big;
      const Vector3d o(r(rng), r(rng), r(rng)), u(small(rng), small(rng), small(rng)),
          v(small(rng), small(rng), small(rng));
      const double scale = std::ldexp(1.0, static_cast<int>(rng() % 40) - 30);
      const Vector3d shift = Vector3d(big(rng), big(rng), big(rng)) * std::ldexp(1.0, -10);
      for (auto& q : p) q = (o + static_cast<double>(small(rng)) * u + static_cast<double>(small(rng)) * v) * scale + shift;
    } else if (kind == 2) {  // z = x, mixed magnitudes
      for (auto& q : p) {
        const double x = random_bits(rng, -30, 30);
        q = Vector3d(x, random_bits(rng, -30, 30), x);
      }
    } else if (kind == 3) {  // z = x + y with exactly representable sums
      for (auto& q : p) {
        const double x = random_bits(rng, -10, 10), y = std::ldexp(std::round(std::ldexp(random_bits(rng, -10, 10), 20)), -20);
        const double xr = std::ldexp(std::round(std::ldexp(x, 20)), -20);
        q = Vector3d(xr, y, xr + y);
      }
    } else if (kind == 4) {  // a, b, c collinear (any d gives 0)
      const Vector3d a(random_bits(rng, -5, 8), random_bits(rng, -5, 8), random_bits(rng, -5, 8));
      const Vector3d dir(static_cast<double>(small(rng)), static_cast<double>(small(rng)), static_cast<double>(small(rng)));
      const double s1 = std::ldexp(1.0, -static_cast<int>(rng() % 8)), s2 = static_cast<double>(small(rng)) / 64.0;
      p[0] = a;
      p[1] = a + s1 * dir;
      p[2] = a + s2 * dir;
      p[3] = Vector3d(random_bits(rng, -5, 8), random_bits(rng, -5, 8), random_bits(rng, -5, 8));
    } else {  // repeated points, axis-aligned flat patches
      for (auto& q : p) q = Vector3d(static_cast<double>(small(rng)) * 0.1, static_cast<double>(small(rng)) * 0.3, 1.7);
      if (rng() & 1) p[rng() % 4] = p[rng() % 4];
    }
    compare3(p[0], p[1], p[2], p[3], t);
    if (i % 3 == 0) compare3(p[0], p[1], p[2], nudge(p[3], rng), t);
  }
  t.print("orient3d exactly degenerate");
  EXPECT_EQ(t.mismatches, 0);
  EXPECT_GT(t.zero, t.cases / 2);
  EXPECT_GT(t.undecided, t.cases / 2);
}

TEST(PredicatesEquivalence, Orient3dMixedMagnitudes) {
  // Coordinates with random significands and exponents: many inexact differences, some
  // nearly coplanar by construction (d on the rounded plane).
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> w(-1.0, 2.0);
  Tally t;
  for (int i = 0; i < 300000; ++i) {
    auto rp = [&] { return Vector3d(random_bits(rng, -20, 20), random_bits(rng, -20, 20), random_bits(rng, -20, 20)); };
    const Vector3d a = rp(), b = rp(), c = rp();
    const Vector3d d = i % 2 ? rp() : Vector3d(a + w(rng) * (b - a) + w(rng) * (c - a));
    compare3(a, b, c, d, t);
  }
  t.print("orient3d mixed magnitudes");
  EXPECT_EQ(t.mismatches, 0);
  EXPECT_GT(t.undecided, t.cases / 20);
}

TEST(PredicatesEquivalence, Orient2d) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> mm(-300.0, 300.0), w(-1.5, 2.5);
  std::uniform_int_distribution<long long> small(-50, 50);
  Tally t;
  for (int i = 0; i < 1000000; ++i) {
    double v[6];
    const int kind = i % 6;
    if (kind == 5) {  // mixed magnitudes (inexact differences), c on the rounded line ab
      for (int k = 0; k < 4; ++k) v[k] = random_bits(rng, -20, 20);
      const double s = w(rng);
      v[4] = v[0] + s * (v[2] - v[0]);
      v[5] = v[1] + s * (v[3] - v[1]);
    } else if (kind == 0) {  // random
      for (double& x : v) x = mm(rng);
    } else if (kind == 1 || kind == 2) {  // c on the rounded line ab (double or float), maybe nudged
      for (int k = 0; k < 4; ++k) v[k] = mm(rng) * std::ldexp(1.0, -static_cast<int>(rng() % 20));
      const double s = w(rng);
      v[4] = v[0] + s * (v[2] - v[0]);
      v[5] = v[1] + s * (v[3] - v[1]);
      if (kind == 2)
        for (double& x : v) x = static_cast<float>(x);
      if (rng() & 1) {
        double& x = v[4 + rng() % 2];
        x = std::nextafter(x, (rng() & 1) ? INFINITY : -INFINITY);
      }
    } else if (kind == 3) {  // exactly collinear lattice points, scaled and shifted
      const double ox = static_cast<double>(small(rng)), oy = static_cast<double>(small(rng));
      const double ux = static_cast<double>(small(rng)), uy = static_cast<double>(small(rng));
      const double scale = std::ldexp(1.0, static_cast<int>(rng() % 40) - 30), shift = mm(rng);
      for (int k = 0; k < 3; ++k) {
        const double s = static_cast<double>(small(rng));
        v[2 * k] = (ox + s * ux) * scale + std::ldexp(std::round(shift), 0);
        v[2 * k + 1] = (oy + s * uy) * scale;
      }
    } else {  // on y = x with mixed magnitudes (inexact differences), or repeated points
      for (int k = 0; k < 3; ++k) v[2 * k] = v[2 * k + 1] = random_bits(rng, -30, 30);
      if (rng() & 1) v[1] = std::nextafter(v[1], INFINITY);
      if (rng() % 4 == 0) {
        v[2] = v[0];
        v[3] = v[1];
      }
    }
    compare2(v[0], v[1], v[2], v[3], v[4], v[5], t);
  }
  t.print("orient2d");
  EXPECT_EQ(t.mismatches, 0);
  EXPECT_GT(t.undecided, t.cases / 3);
  EXPECT_GT(t.zero, t.cases / 10);
}
