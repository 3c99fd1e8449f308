// Adaptive predicates after Shewchuk 1997: evaluate in doubles and accept the sign when |det|
// exceeds the a-priori bound (stage A); otherwise the exact determinant of the rounded
// differences (stage B), which is the answer when the differences were exact (the common
// case on meshes: nearby coordinates subtract exactly, Sterbenz); otherwise a corrected
// estimate (stage C); otherwise the full expansion evaluation (stage D).
// Compiled with -ffp-contract=off (CMakeLists): the error-free transformations below rely on
// each operation being rounded separately.
#include "check/predicates.h"

#include <algorithm>
#include <cmath>
#include <utility>

namespace ctmesh::check {

namespace {

// Error bounds of Shewchuk 1997 (section 4.3, predicates.c's exactinit() with epsilon = 2^-53):
// stage A is the plain double evaluation, stage B the exact determinant of the rounded
// coordinate differences, stage C stage B plus a first-order correction by the differences'
// round-off tails. Each bound is proven for round-to-nearest doubles without overflow or
// underflow; a stage accepts its sign only when |det| exceeds its bound strictly.
constexpr double kEps = 1.1102230246251565e-16;  // 2^-53, half an ulp of 1
constexpr double kResultErrBound = (3.0 + 8.0 * kEps) * kEps;
constexpr double kO3dErrBound = (7.0 + 56.0 * kEps) * kEps;  // stage A
constexpr double kO3dErrBoundB = (3.0 + 28.0 * kEps) * kEps;
constexpr double kO3dErrBoundC = (26.0 + 288.0 * kEps) * kEps * kEps;
constexpr double kCcwErrBound = (3.0 + 16.0 * kEps) * kEps;  // stage A
constexpr double kCcwErrBoundB = (2.0 + 12.0 * kEps) * kEps;
constexpr double kCcwErrBoundC = (9.0 + 64.0 * kEps) * kEps * kEps;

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
inline double two_diff_tail(double a, double b, double x) {  // x = fl(a − b): the error a − b − x
  const double bv = a - x, av = x + bv;
  return (a - av) + (bv - b);
}
inline void two_product(double a, double b, double& x, double& y) {
  x = a * b;
  y = std::fma(a, b, -x);
}
// (a1 + a0) − (b1 + b0) as the 4-component expansion x[0..3] (Shewchuk's Two_Two_Diff; the
// components may be zero).
inline void two_two_diff(double a1, double a0, double b1, double b0, double* x) {
  double i, j, z0;
  two_diff(a0, b0, i, x[0]);
  two_sum(a1, i, j, z0);
  two_diff(z0, b1, i, x[1]);
  two_sum(j, i, x[3], x[2]);
}
inline int sign(double v) { return v > 0 ? 1 : (v < 0 ? -1 : 0); }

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

// h = e + f by merging (Shewchuk's fast_expansion_sum_zeroelim: needs round-to-even, which
// IEEE doubles give); e and f non-empty, h not aliasing them, size >= n + m.
int fast_sum(int n, const double* e, int m, const double* f, double* h) {
  int i = 0, j = 0, k = 0;
  double enow = e[0], fnow = f[0], q, qn, hh;
  auto next_e = [&] { enow = ++i < n ? e[i] : 0.0; };
  auto next_f = [&] { fnow = ++j < m ? f[j] : 0.0; };
  if ((fnow > enow) == (fnow > -enow)) {
    q = enow;
    next_e();
  } else {
    q = fnow;
    next_f();
  }
  if (i < n && j < m) {
    if ((fnow > enow) == (fnow > -enow)) {
      fast_two_sum(enow, q, qn, hh);
      next_e();
    } else {
      fast_two_sum(fnow, q, qn, hh);
      next_f();
    }
    q = qn;
    if (hh != 0.0) h[k++] = hh;
    while (i < n && j < m) {
      if ((fnow > enow) == (fnow > -enow)) {
        two_sum(q, enow, qn, hh);
        next_e();
      } else {
        two_sum(q, fnow, qn, hh);
        next_f();
      }
      q = qn;
      if (hh != 0.0) h[k++] = hh;
    }
  }
  while (i < n) {
    two_sum(q, enow, qn, hh);
    next_e();
    q = qn;
    if (hh != 0.0) h[k++] = hh;
  }
  while (j < m) {
    two_sum(q, fnow, qn, hh);
    next_f();
    q = qn;
    if (hh != 0.0) h[k++] = hh;
  }
  if (q != 0.0 || k == 0) h[k++] = q;
  return k;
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

// h = e * f; n, m <= 16, size >= 2 n m.
int product(int n, const double* e, int m, const double* f, double* h) {
  double t[32], acc[2][256], tmp[256];
  int len = 0, cur = 0;
  for (int j = 0; j < m; ++j) {
    const int tl = scale(n, e, f[j], t);
    if (len == 0) {
      for (int i = 0; i < tl; ++i) acc[cur][i] = t[i];
      len = tl;
    } else {
      len = sum(len, acc[cur], tl, t, acc[1 - cur], tmp);
      cur = 1 - cur;
    }
  }
  for (int i = 0; i < len; ++i) h[i] = acc[cur][i];
  return len;
}

int negate(int n, double* e) {
  for (int i = 0; i < n; ++i) e[i] = -e[i];
  return n;
}

int sign_of(int n, const double* e) { return sign(e[n - 1]); }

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

// Stage D: the exact determinant of the exact coordinate differences (each a 2-term
// expansion), whatever the stages before found.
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

// Stages B and C of Shewchuk's orient3dadapt, then stage D. `permanent` is stage A's.
int orient3d_adapt(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                   const Eigen::Vector3d& d, double permanent) {
  const double adx = a.x() - d.x(), bdx = b.x() - d.x(), cdx = c.x() - d.x();
  const double ady = a.y() - d.y(), bdy = b.y() - d.y(), cdy = c.y() - d.y();
  const double adz = a.z() - d.z(), bdz = b.z() - d.z(), cdz = c.z() - d.z();
  // A coordinate shared by all four points (a flat, axis-aligned patch) makes a column of the
  // matrix zero: the determinant is exactly 0 (x − y rounds to 0 only when x == y).
  if ((adx == 0.0 && bdx == 0.0 && cdx == 0.0) || (ady == 0.0 && bdy == 0.0 && cdy == 0.0) ||
      (adz == 0.0 && bdz == 0.0 && cdz == 0.0))
    return 0;
  double p1, p0, q1, q0, bc[4], ca[4], ab[4];
  two_product(bdx, cdy, p1, p0);
  two_product(cdx, bdy, q1, q0);
  two_two_diff(p1, p0, q1, q0, bc);
  two_product(cdx, ady, p1, p0);
  two_product(adx, cdy, q1, q0);
  two_two_diff(p1, p0, q1, q0, ca);
  two_product(adx, bdy, p1, p0);
  two_product(bdx, ady, q1, q0);
  two_two_diff(p1, p0, q1, q0, ab);
  double adet[8], bdet[8], cdet[8], abdet[16], fin[24];
  const int alen = scale(4, bc, adz, adet), blen = scale(4, ca, bdz, bdet), clen = scale(4, ab, cdz, cdet);
  const int ablen = fast_sum(alen, adet, blen, bdet, abdet);
  const int finlen = fast_sum(ablen, abdet, clen, cdet, fin);
  // fin is the exact determinant of the rounded differences.
  double det = 0.0;
  for (int i = 0; i < finlen; ++i) det += fin[i];
  const double bound_b = kO3dErrBoundB * permanent;
  if (det > bound_b) return 1;
  if (-det > bound_b) return -1;
  const double adxt = two_diff_tail(a.x(), d.x(), adx), bdxt = two_diff_tail(b.x(), d.x(), bdx),
               cdxt = two_diff_tail(c.x(), d.x(), cdx), adyt = two_diff_tail(a.y(), d.y(), ady),
               bdyt = two_diff_tail(b.y(), d.y(), bdy), cdyt = two_diff_tail(c.y(), d.y(), cdy),
               adzt = two_diff_tail(a.z(), d.z(), adz), bdzt = two_diff_tail(b.z(), d.z(), bdz),
               cdzt = two_diff_tail(c.z(), d.z(), cdz);
  if (adxt == 0.0 && bdxt == 0.0 && cdxt == 0.0 && adyt == 0.0 && bdyt == 0.0 && cdyt == 0.0 && adzt == 0.0 &&
      bdzt == 0.0 && cdzt == 0.0)
    return sign_of(finlen, fin);  // the differences are exact, so fin is the determinant
  const double bound_c = kO3dErrBoundC * permanent + kResultErrBound * std::fabs(det);
  det += (adz * ((bdx * cdyt + cdy * bdxt) - (bdy * cdxt + cdx * bdyt)) + adzt * (bdx * cdy - bdy * cdx)) +
         (bdz * ((cdx * adyt + ady * cdxt) - (cdy * adxt + adx * cdyt)) + bdzt * (cdx * ady - cdy * adx)) +
         (cdz * ((adx * bdyt + bdy * adxt) - (ady * bdxt + bdx * adyt)) + cdzt * (adx * bdy - ady * bdx));
  if (det > bound_c) return 1;
  if (-det > bound_c) return -1;
  return orient3d_exact(a, b, c, d);
}

// Stages B and C of Shewchuk's orient2dadapt, then stage D. `detsum` is stage A's.
int orient2d_adapt(double ax, double ay, double bx, double by, double cx, double cy, double detsum) {
  const double acx = ax - cx, bcx = bx - cx, acy = ay - cy, bcy = by - cy;
  if ((acx == 0.0 && bcx == 0.0) || (acy == 0.0 && bcy == 0.0)) return 0;  // a zero column, as above
  double l1, l0, r1, r0, B[4];
  two_product(acx, bcy, l1, l0);
  two_product(acy, bcx, r1, r0);
  two_two_diff(l1, l0, r1, r0, B);
  double det = ((B[0] + B[1]) + B[2]) + B[3];
  const double bound_b = kCcwErrBoundB * detsum;
  if (det > bound_b) return 1;
  if (-det > bound_b) return -1;
  const double acxt = two_diff_tail(ax, cx, acx), bcxt = two_diff_tail(bx, cx, bcx),
               acyt = two_diff_tail(ay, cy, acy), bcyt = two_diff_tail(by, cy, bcy);
  if (acxt == 0.0 && bcxt == 0.0 && acyt == 0.0 && bcyt == 0.0) {
    // B is exact; its largest non-zero component carries the sign.
    for (int i = 3; i >= 0; --i)
      if (B[i] != 0.0) return sign(B[i]);
    return 0;
  }
  const double bound_c = kCcwErrBoundC * detsum + kResultErrBound * std::fabs(det);
  det += (acx * bcyt + bcy * acxt) - (acy * bcxt + bcx * acyt);
  if (det > bound_c) return 1;
  if (-det > bound_c) return -1;
  return orient2d_exact(ax, ay, bx, by, cx, cy);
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
  return orient3d_adapt(a, b, c, d, permanent);
}

int orient2d(double ax, double ay, double bx, double by, double cx, double cy) {
  const double left = (ax - cx) * (by - cy), right = (ay - cy) * (bx - cx);
  const double det = left - right;
  const double detsum = std::fabs(left) + std::fabs(right);
  const double bound = kCcwErrBound * detsum;
  if (det > bound) return 1;
  if (-det > bound) return -1;
  return orient2d_adapt(ax, ay, bx, by, cx, cy, detsum);
}

bool collinear(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  // Collinear in 3-D iff collinear in all three coordinate projections.
  return orient2d(a.x(), a.y(), b.x(), b.y(), c.x(), c.y()) == 0 &&
         orient2d(a.y(), a.z(), b.y(), b.z(), c.y(), c.z()) == 0 &&
         orient2d(a.z(), a.x(), b.z(), b.x(), c.z(), c.x()) == 0;
}

namespace {

struct P2 {
  double x, y;
};

// Projection that keeps the triangle non-degenerate: drop the axis with an exact non-zero
// 2-D orientation, preferring the dominant normal component.
int projection_axis(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c, int* orient) {
  const Eigen::Vector3d n = (b - a).cross(c - a).cwiseAbs();
  int order[3] = {0, 1, 2};
  if (n[order[1]] > n[order[0]]) std::swap(order[0], order[1]);
  if (n[order[2]] > n[order[0]]) std::swap(order[0], order[2]);
  for (int drop : order) {
    const int i = (drop + 1) % 3, j = (drop + 2) % 3;
    const int o = orient2d(a[i], a[j], b[i], b[j], c[i], c[j]);
    if (o != 0) {
      *orient = o;
      return drop;
    }
  }
  *orient = 0;
  return -1;
}

P2 proj(const Eigen::Vector3d& p, int drop) { return {p[(drop + 1) % 3], p[(drop + 2) % 3]}; }

int o2(const P2& a, const P2& b, const P2& c) { return orient2d(a.x, a.y, b.x, b.y, c.x, c.y); }

bool on_collinear_segment(const P2& p, const P2& q, const P2& r) {  // r collinear with pq
  return std::min(p.x, q.x) <= r.x && r.x <= std::max(p.x, q.x) && std::min(p.y, q.y) <= r.y &&
         r.y <= std::max(p.y, q.y);
}

bool segments_intersect_2d(const P2& p, const P2& q, const P2& r, const P2& s) {
  const int d1 = o2(p, q, r), d2 = o2(p, q, s), d3 = o2(r, s, p), d4 = o2(r, s, q);
  if (d1 * d2 < 0 && d3 * d4 < 0) return true;
  if (d1 == 0 && on_collinear_segment(p, q, r)) return true;
  if (d2 == 0 && on_collinear_segment(p, q, s)) return true;
  if (d3 == 0 && on_collinear_segment(r, s, p)) return true;
  if (d4 == 0 && on_collinear_segment(r, s, q)) return true;
  return false;
}

bool point_in_triangle_2d(const P2& p, const P2& a, const P2& b, const P2& c, int orient) {
  return o2(a, b, p) * orient >= 0 && o2(b, c, p) * orient >= 0 && o2(c, a, p) * orient >= 0;
}

// Coplanar closed segment vs closed triangle.
bool coplanar_segment_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& a,
                               const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  int orient = 0;
  const int drop = projection_axis(a, b, c, &orient);
  if (drop < 0) return false;  // degenerate triangle: excluded by contract
  const P2 P = proj(p, drop), Q = proj(q, drop), A = proj(a, drop), B = proj(b, drop), C = proj(c, drop);
  if (point_in_triangle_2d(P, A, B, C, orient) || point_in_triangle_2d(Q, A, B, C, orient)) return true;
  return segments_intersect_2d(P, Q, A, B) || segments_intersect_2d(P, Q, B, C) || segments_intersect_2d(P, Q, C, A);
}

}  // namespace

bool segment_triangle_intersect(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& a,
                                const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const int sp = orient3d(a, b, c, p), sq = orient3d(a, b, c, q);
  if (sp * sq > 0) return false;
  if (sp == 0 && sq == 0) return coplanar_segment_triangle(p, q, a, b, c);
  // The line pq crosses the plane at a point of the closed segment; it is inside the closed
  // triangle iff the line passes on the same side of all three edges (zeros allowed).
  const int o1 = orient3d(p, q, a, b), o2v = orient3d(p, q, b, c), o3 = orient3d(p, q, c, a);
  const bool has_pos = o1 > 0 || o2v > 0 || o3 > 0, has_neg = o1 < 0 || o2v < 0 || o3 < 0;
  return !(has_pos && has_neg);
}

bool triangles_intersect(const Eigen::Vector3d& a0, const Eigen::Vector3d& a1, const Eigen::Vector3d& a2,
                         const Eigen::Vector3d& b0, const Eigen::Vector3d& b1, const Eigen::Vector3d& b2) {
  const int s0 = orient3d(a0, a1, a2, b0), s1 = orient3d(a0, a1, a2, b1), s2 = orient3d(a0, a1, a2, b2);
  if ((s0 > 0 && s1 > 0 && s2 > 0) || (s0 < 0 && s1 < 0 && s2 < 0)) return false;
  const int t0 = orient3d(b0, b1, b2, a0), t1 = orient3d(b0, b1, b2, a1), t2 = orient3d(b0, b1, b2, a2);
  if ((t0 > 0 && t1 > 0 && t2 > 0) || (t0 < 0 && t1 < 0 && t2 < 0)) return false;
  // A non-empty intersection of two closed triangles always contains a point of an edge of one
  // of them lying in the other (its boundary is made of edge pieces), coplanar or not.
  return segment_triangle_intersect(a0, a1, b0, b1, b2) || segment_triangle_intersect(a1, a2, b0, b1, b2) ||
         segment_triangle_intersect(a2, a0, b0, b1, b2) || segment_triangle_intersect(b0, b1, a0, a1, a2) ||
         segment_triangle_intersect(b1, b2, a0, a1, a2) || segment_triangle_intersect(b2, b0, a0, a1, a2);
}

}  // namespace ctmesh::check
