// Exactness of the filtered predicates against integer arithmetic, and the triangle pair
// predicates on hand-built configurations.
#include "check/predicates.h"

#include <gtest/gtest.h>

#include <random>

using namespace ctmesh::check;
using Eigen::Vector3d;

namespace {
__extension__ typedef __int128 I;
int sgn(I v) { return v > 0 ? 1 : (v < 0 ? -1 : 0); }
// Reference: det[a−d, b−d, c−d] on integers (exact in 128 bits for |coord| < 2^30).
int orient3d_int(const long long* a, const long long* b, const long long* c, const long long* d) {
  I m[3][3];
  for (int k = 0; k < 3; ++k) {
    m[0][k] = a[k] - d[k];
    m[1][k] = b[k] - d[k];
    m[2][k] = c[k] - d[k];
  }
  return sgn(m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
             m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]));
}
}  // namespace

TEST(Predicates, Orient3dSignConvention) {
  // d below the counter-clockwise triangle (z = 0 seen from +z): +1.
  EXPECT_EQ(orient3d({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1}), 1);
  EXPECT_EQ(orient3d({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}), -1);
  EXPECT_EQ(orient3d({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {7, -3, 0}), 0);
  EXPECT_EQ(orient2d(0, 0, 1, 0, 0, 1), 1);
  EXPECT_EQ(orient2d(0, 0, 1, 1, 3, 3), 0);
}

TEST(Predicates, Orient3dIsExactOnNearlyCoplanarIntegerPoints) {
  // Integer coordinates up to 2^29 scaled by 2^-20 are exact doubles whose products round, so
  // the floating-point filter cannot decide the nearly coplanar cases: the exact path must.
  std::mt19937_64 rng(12345);
  std::uniform_int_distribution<long long> coord(-(1LL << 29), 1LL << 29);
  std::uniform_int_distribution<int> nudge(-1, 1);
  std::uniform_real_distribution<double> w(-1.0, 2.0);
  const double scale = std::ldexp(1.0, -20);
  int zeros = 0, mismatches = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    long long a[3], b[3], c[3], d[3];
    for (int k = 0; k < 3; ++k) {
      a[k] = coord(rng) / 4;
      b[k] = coord(rng) / 4;
      c[k] = coord(rng) / 4;
    }
    // d near the plane: even trials an integer affine combination of a, b, c (exactly coplanar)
    // nudged by −1, 0 or 1 unit in one coordinate; odd trials a rounded real combination.
    if (trial % 2 == 0) {
      const long long s = trial % 5 - 2, t = trial % 3 - 1;
      for (int k = 0; k < 3; ++k) d[k] = a[k] + s * (b[k] - a[k]) + t * (c[k] - a[k]);
      d[trial % 3] += nudge(rng);
    } else {
      const double s = w(rng), t = w(rng);
      for (int k = 0; k < 3; ++k) d[k] = std::llround(a[k] + s * (b[k] - a[k]) + t * (c[k] - a[k])) + nudge(rng);
    }
    Vector3d A, B, C, D;
    for (int k = 0; k < 3; ++k) {
      A[k] = a[k] * scale;
      B[k] = b[k] * scale;
      C[k] = c[k] * scale;
      D[k] = d[k] * scale;
    }
    const int expect = orient3d_int(a, b, c, d);
    zeros += expect == 0;
    mismatches += orient3d(A, B, C, D) != expect;
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(zeros, 0);  // some exactly coplanar cases were produced and decided as 0
}

TEST(Predicates, Orient2dIsExactNearALine) {
  // Shewchuk's example: points near the line y = x, perturbed by multiples of 2^-53.
  const double u = std::ldexp(1.0, -53);
  for (int i = -8; i <= 8; ++i)
    for (int j = -8; j <= 8; ++j) {
      const double px = 0.5 + i * u, py = 0.5 + j * u;
      // det = (px − 24)(12 − 24) − (py − 24)(12 − 24) = 12 (py − px).
      const int expect = (j > i) ? 1 : (j < i ? -1 : 0);
      EXPECT_EQ(orient2d(px, py, 12, 12, 24, 24), expect) << i << " " << j;
    }
}

TEST(Predicates, TrianglePairs) {
  const Vector3d a0(0, 0, 0), a1(4, 0, 0), a2(0, 4, 0);
  // Piercing: a vertical triangle through the interior.
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {1, 1, -1}, {1, 1, 1}, {2, 1, 1}));
  // Above, disjoint.
  EXPECT_FALSE(triangles_intersect(a0, a1, a2, {1, 1, 0.5}, {2, 1, 1}, {1, 2, 1}));
  // Touching at a single point (a vertex of b on the interior of a): closed sets intersect.
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {1, 1, 0}, {1, 1, 2}, {2, 1, 2}));
  // Coplanar overlapping, coplanar contained, coplanar disjoint.
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {1, 1, 0}, {5, 1, 0}, {1, 5, 0}));
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {0.5, 0.5, 0}, {1, 0.5, 0}, {0.5, 1, 0}));
  EXPECT_FALSE(triangles_intersect(a0, a1, a2, {3, 3, 0}, {5, 3, 0}, {3, 5, 0}));
  // Nearly coplanar: b lifted by one ulp of 1 above the plane does not touch a.
  const double up = std::nextafter(0.0, 1.0);
  EXPECT_FALSE(triangles_intersect(a0, a1, a2, {1, 1, up}, {2, 1, up}, {1, 2, up}));
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {1, 1, up}, {2, 1, -up}, {1, 2, up}));
  // Segment on the triangle's edge line but beyond it.
  EXPECT_FALSE(segment_triangle_intersect({5, 0, 0}, {6, 0, 0}, a0, a1, a2));
  EXPECT_TRUE(segment_triangle_intersect({3, 0, 0}, {6, 0, 0}, a0, a1, a2));
  EXPECT_TRUE(collinear({0, 0, 0}, {1, 2, 3}, {2, 4, 6}));
  EXPECT_FALSE(collinear({0, 0, 0}, {1, 2, 3}, {2, 4, 6.000000001}));
}
