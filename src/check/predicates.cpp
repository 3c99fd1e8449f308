// Filtered predicates: evaluate in doubles, accept the sign when |det| exceeds Shewchuk's
// a-priori bound (errboundA), otherwise recompute exactly with expansion arithmetic.
// Compiled with -ffp-contract=off (CMakeLists): the error-free transformations below rely on
// each operation being rounded separately.
#include "check/predicates.h"

#include <array>
#include <cmath>

namespace ctmesh::check {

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
