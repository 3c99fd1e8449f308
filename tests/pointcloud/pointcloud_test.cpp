// Tests of src/pointcloud: kd-tree, contours and points, normals, bilateral filter.
// Ground truth is analytic: a sphere (or cylinder) rendered as a Gaussian-blurred edge,
// for which the 50 % level lies exactly on the surface of a plane and within
// ~σ²/R of it on a sphere of radius R.

#include "pointcloud/bilateral.h"
#include "pointcloud/contours.h"
#include "pointcloud/knn.h"
#include "pointcloud/normals.h"

#include "core/errors.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <tuple>
#include <vector>

namespace ctmesh::pointcloud {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kBoneHu = 1000.0;
constexpr double kIsoHu = 500.0;

/// Analytic test shape: signed distance (mm, positive outside) and outward normal.
struct Sphere {
  Eigen::Vector3d centre;
  double radius_mm;
  double sd(const Eigen::Vector3d& p) const { return (p - centre).norm() - radius_mm; }
  Eigen::Vector3d normal(const Eigen::Vector3d& p) const { return (p - centre).normalized(); }
};

struct Cylinder {  // infinite along z
  Eigen::Vector2d centre;
  double radius_mm;
  double sd(const Eigen::Vector3d& p) const { return (p.head<2>() - centre).norm() - radius_mm; }
  Eigen::Vector3d normal(const Eigen::Vector3d& p) const {
    const Eigen::Vector2d d = (p.head<2>() - centre).normalized();
    return {d.x(), d.y(), 0.0};
  }
};

/// Grey volume 0 HU outside, 1000 HU inside, edge blurred by a Gaussian of `blur_mm`
/// across the surface, plus seeded Gaussian noise; the mask is value >= 500 HU.
template <class Shape>
std::pair<Volume, Mask> render(const Shape& shape, int nx, int ny, int nz, double sxy, double sz, double blur_mm,
                               double noise_hu, unsigned seed) {
  Volume v;
  v.grid = Grid::uniform(nx, ny, nz, sxy, sxy, sz);
  v.values.resize(v.grid.voxel_count());
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_hu);
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const double d = shape.sd(v.grid.grid_mm(i, j, k));
        double val = kBoneHu * 0.5 * std::erfc(d / (std::sqrt(2.0) * blur_mm));
        if (noise_hu > 0) val += noise(rng);
        v.values[v.grid.index(i, j, k)] = static_cast<float>(val);
      }
  Mask m;
  m.grid = v.grid;
  m.labels.resize(v.grid.voxel_count());
  for (std::size_t n = 0; n < v.values.size(); ++n) m.labels[n] = v.values[n] >= kIsoHu ? 1 : 0;
  return {std::move(v), std::move(m)};
}

double angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180.0 / kPi;
}

struct Accuracy {
  double mean_abs_mm = 0, mean_signed_mm = 0, max_abs_mm = 0, normal_rms_deg = 0;
  std::size_t n = 0;
};

template <class Shape>
Accuracy accuracy(const PointCloud& c, const Shape& s, int only_source = -1) {
  Accuracy a;
  double ang2 = 0;
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (only_source >= 0 && static_cast<int>(c.source[i]) != only_source) continue;
    const double d = s.sd(c.points[i]);
    a.mean_abs_mm += std::abs(d);
    a.mean_signed_mm += d;
    a.max_abs_mm = std::max(a.max_abs_mm, std::abs(d));
    if (c.has_normals()) ang2 += std::pow(angle_deg(c.normals[i], s.normal(c.points[i])), 2);
    ++a.n;
  }
  if (a.n) {
    a.mean_abs_mm /= a.n;
    a.mean_signed_mm /= a.n;
    a.normal_rms_deg = std::sqrt(ang2 / a.n);
  }
  return a;
}

// The sphere phantom of most tests: R = 6 mm at 0.352 × 0.352 × 1.0 mm, 20 HU noise.
const Sphere kSphere{{8.4, 8.4, 8.0}, 6.0};
std::pair<Volume, Mask> sphere_volume(double noise_hu = 20.0, double sz = 1.0) {
  return render(kSphere, 48, 48, static_cast<int>(std::lround(16.0 / sz)) + 1, 0.352, sz, 0.3, noise_hu, 7u);
}

// ---------------------------------------------------------------- kd-tree

TEST(KdTree, KnnAndRadiusMatchBruteForce) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-5.0, 5.0);
  std::vector<Eigen::Vector3d> pts(2000);
  for (auto& p : pts) p = {u(rng), u(rng), u(rng)};
  const KdTree tree(pts);
  ASSERT_EQ(tree.size(), pts.size());
  for (int q = 0; q < 50; ++q) {
    const int self = q * 37;
    const Eigen::Vector3d& p = pts[static_cast<std::size_t>(self)];
    std::vector<std::pair<double, int>> brute;
    for (std::size_t i = 0; i < pts.size(); ++i)
      if (static_cast<int>(i) != self) brute.emplace_back((pts[i] - p).squaredNorm(), static_cast<int>(i));
    std::sort(brute.begin(), brute.end());
    const auto nn = tree.knn(p, 10, self);
    ASSERT_EQ(nn.size(), 10u);
    for (int n = 0; n < 10; ++n) {
      EXPECT_EQ(nn[static_cast<std::size_t>(n)].index, brute[static_cast<std::size_t>(n)].second);
      EXPECT_NEAR(nn[static_cast<std::size_t>(n)].distance_sq_mm2, brute[static_cast<std::size_t>(n)].first, 1e-12);
    }
    const double r = 1.3;
    const auto rad = tree.radius(p, r, self);
    std::size_t expect = 0;
    while (expect < brute.size() && brute[expect].first <= r * r) ++expect;
    ASSERT_EQ(rad.size(), expect) << "radius search must square the radius";
    for (std::size_t n = 0; n < rad.size(); ++n) EXPECT_EQ(rad[n].index, brute[n].second);
  }
  // Without exclusion the query point itself comes first at distance 0.
  const auto with_self = tree.knn(pts[5], 3);
  ASSERT_EQ(with_self.size(), 3u);
  EXPECT_EQ(with_self[0].index, 5);
  EXPECT_EQ(with_self[0].distance_sq_mm2, 0.0);
  // A small tree returns what it has.
  const KdTree small({{0, 0, 0}, {1, 0, 0}});
  EXPECT_EQ(small.knn({0, 0, 0}, 10, 0).size(), 1u);
  const KdTree empty({});
  EXPECT_TRUE(empty.knn({0, 0, 0}, 3).empty());
}

TEST(KdTree, SliceBalancedNeighbourhoodTakesFourOwnAndSixOther) {
  // Three slices 1 mm apart sampled densely along x only (collinear within a slice).
  PointCloud c;
  for (int k = 0; k < 3; ++k)
    for (int i = 0; i < 40; ++i) {
      c.points.emplace_back(0.35 * i, 0.0, 1.0 * k);
      c.slice.push_back(k);
      c.source.push_back(PointSource::contour);
    }
  const KdTree tree(c.points);
  NeighbourhoodParams p;
  const int q = 40 + 20;  // middle slice, middle point
  const auto nb = neighbourhood(c, tree, q, p);
  ASSERT_EQ(nb.size(), 10u);
  int own = 0, below = 0, above = 0;
  for (const auto& n : nb) {
    EXPECT_NE(n.index, q);
    const int s = c.slice[static_cast<std::size_t>(n.index)];
    own += s == 1;
    below += s == 0;
    above += s == 2;
  }
  EXPECT_EQ(own, 4);
  EXPECT_EQ(below + above, 6);
  EXPECT_GE(below, 2);
  EXPECT_GE(above, 2);
  // Plain kNN for the same point stays (mostly) on its own slice.
  p.slice_balanced = false;
  int own_plain = 0;
  for (const auto& n : neighbourhood(c, tree, q, p)) own_plain += c.slice[static_cast<std::size_t>(n.index)] == 1;
  EXPECT_GE(own_plain, 6);
  NeighbourhoodParams bad;
  bad.k = 2;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.own_slice = 11;
  EXPECT_THROW(bad.validate(), InvalidParameter);
}

TEST(KdTree, OneQueryGivesThePlainNearestAndTheBufferQueryTheSameNeighbours) {
  // A lattice (many exactly equal distances: ties in every query) on three slices, a few
  // duplicate points, and gap samples (slice -1) between the slices.
  PointCloud c;
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 6; ++j)
      for (int i = 0; i < 12; ++i) {
        c.points.emplace_back(0.5 * i, 0.5 * j, 1.0 * k);
        c.slice.push_back(k);
        c.source.push_back(PointSource::contour);
      }
  for (int i = 0; i < 12; ++i) {
    c.points.emplace_back(0.5 * i, 1.0, 0.5);
    c.slice.push_back(-1);
    c.source.push_back(PointSource::gap);
  }
  for (int d = 0; d < 4; ++d) {  // duplicates of lattice points
    c.points.push_back(c.points[static_cast<std::size_t>(7 * d + 3)]);
    c.slice.push_back(c.slice[static_cast<std::size_t>(7 * d + 3)]);
    c.source.push_back(PointSource::contour);
  }
  const KdTree tree(c.points);
  for (const int k : {3, 10, 16}) {
    NeighbourhoodParams p;
    p.k = k;
    p.own_slice = std::min(4, k);
    for (int i = 0; i < static_cast<int>(c.size()); ++i) {
      std::vector<Neighbour> plain;
      const std::vector<Neighbour> nb = neighbourhood(c, tree, i, p, &plain);
      const std::vector<Neighbour> without = neighbourhood(c, tree, i, p);
      const std::vector<Neighbour> want = tree.knn(c.points[static_cast<std::size_t>(i)], k, i);
      ASSERT_EQ(nb.size(), without.size());
      for (std::size_t m = 0; m < nb.size(); ++m) EXPECT_EQ(nb[m].index, without[m].index);
      ASSERT_EQ(plain.size(), want.size()) << "point " << i << ", k " << k;
      for (std::size_t m = 0; m < want.size(); ++m) {
        EXPECT_EQ(plain[m].index, want[m].index) << "point " << i << ", k " << k << ", rank " << m;
        EXPECT_EQ(plain[m].distance_sq_mm2, want[m].distance_sq_mm2);
      }
      std::vector<std::size_t> idx{99};
      std::vector<double> d2{-1.0};
      tree.knn(c.points[static_cast<std::size_t>(i)], static_cast<std::size_t>(k), idx, d2);
      const std::vector<Neighbour> all = tree.knn(c.points[static_cast<std::size_t>(i)], k);
      ASSERT_EQ(idx.size(), all.size());
      ASSERT_EQ(d2.size(), all.size());
      for (std::size_t m = 0; m < all.size(); ++m) {
        EXPECT_EQ(static_cast<int>(idx[m]), all[m].index);
        EXPECT_EQ(d2[m], all[m].distance_sq_mm2);
      }
    }
  }
  std::vector<std::size_t> idx{1};
  std::vector<double> d2{1.0};
  KdTree(std::vector<Eigen::Vector3d>{}).knn(Eigen::Vector3d::Zero(), 5, idx, d2);
  EXPECT_TRUE(idx.empty() && d2.empty());
}

// ---------------------------------------------------------------- contours

TEST(Contours, DefaultsAndValidation) {
  const ContourParams p;
  EXPECT_EQ(p.source, ContourParams::Source::grey);
  EXPECT_EQ(p.iso_value, 300.0);
  EXPECT_TRUE(p.gap_samples);
  EXPECT_TRUE(p.cap_samples);
  EXPECT_TRUE(p.cap_rim_samples);
  EXPECT_EQ(p.sample_stride_px, 2);
  EXPECT_EQ(p.gap_height, ContourParams::GapHeight::partial_volume);
  EXPECT_EQ(p.dense_gap_max_relative_noise, 0.03);
  EXPECT_TRUE(p.dense_thin_columns);
  ContourParams bad;
  bad.sample_stride_px = 0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.dense_gap_max_relative_noise = -0.1;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.iso_value = std::nan("");
  EXPECT_THROW(bad.validate(), InvalidParameter);
}

TEST(Contours, GreyContoursOfNoisySphereLieOnTheSurface) {
  const auto [vol, mask] = sphere_volume(20.0);
  ContourParams p;
  p.iso_value = kIsoHu;
  const ContourResult r = extract_points(vol, mask, nullptr, p);
  EXPECT_EQ(r.report.open_chains, 0u);
  EXPECT_EQ(r.report.holes, 0u);
  EXPECT_GT(r.report.contour_points, 500u);
  EXPECT_GT(r.report.gap_points, 50u) << "top and bottom of the sphere need gap samples";
  EXPECT_EQ(r.report.cap_points, 0u) << "the sphere is not cut by the first or last slice";
  EXPECT_EQ(r.report.rim_points, 0u);
  ASSERT_EQ(r.cloud.size(), r.report.contour_points + r.report.gap_points + r.report.cap_points + r.report.rim_points);
  ASSERT_TRUE(r.cloud.has_normals());
  ASSERT_EQ(r.contour_id.size(), r.cloud.size());
  for (const Contour& c : r.contours) {
    EXPECT_GT(c.signed_area_mm2, 0.0);
    // The area of a slice circle at its true radius (within a pixel's worth).
    const double dz = vol.grid.slice_z_mm[static_cast<std::size_t>(c.slice)] - kSphere.centre.z();
    const double rr = kSphere.radius_mm * kSphere.radius_mm - dz * dz;
    if (rr > 4.0) {
      EXPECT_NEAR(c.signed_area_mm2, kPi * rr, 0.05 * kPi * rr);
    }
  }
  const Accuracy contour = accuracy(r.cloud, kSphere, static_cast<int>(PointSource::contour));
  const Accuracy gap = accuracy(r.cloud, kSphere, static_cast<int>(PointSource::gap));
  std::printf("contour points: mean |d| %.4f mm, mean d %.4f, max %.4f, in-plane normal rms %.2f deg (n=%zu)\n",
              contour.mean_abs_mm, contour.mean_signed_mm, contour.max_abs_mm, contour.normal_rms_deg, contour.n);
  std::printf("gap points:     mean |d| %.4f mm, mean d %.4f, max %.4f, gradient normal rms %.2f deg (n=%zu)\n",
              gap.mean_abs_mm, gap.mean_signed_mm, gap.max_abs_mm, gap.normal_rms_deg, gap.n);
  EXPECT_LT(contour.mean_abs_mm, 0.05);
  EXPECT_LT(contour.max_abs_mm, 0.2);
  // In-plane polyline normals ignore the z tilt: compare with the truth projected to x–y.
  double inplane2 = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < r.cloud.size(); ++i) {
    if (r.cloud.source[i] != PointSource::contour) continue;
    Eigen::Vector3d t = kSphere.normal(r.cloud.points[i]);
    t.z() = 0;
    inplane2 += std::pow(angle_deg(r.cloud.normals[i], t), 2);
    ++n;
  }
  EXPECT_LT(std::sqrt(inplane2 / n), 10.0);
  // Gap samples: linear interpolation along 1 mm columns is coarser, but still sub-voxel.
  EXPECT_LT(gap.mean_abs_mm, 0.25);
  EXPECT_LT(gap.normal_rms_deg, 20.0);
}

TEST(Contours, ShapeBasedGapHeightsBeatTheLinearColumnCrossing) {
  const auto [vol, mask] = sphere_volume(20.0);
  ContourParams p;
  p.iso_value = kIsoHu;
  const Accuracy pv = accuracy(extract_points(vol, mask, nullptr, p).cloud, kSphere, static_cast<int>(PointSource::gap));
  p.gap_height = ContourParams::GapHeight::shape_based;
  const Accuracy shape = accuracy(extract_points(vol, mask, nullptr, p).cloud, kSphere, static_cast<int>(PointSource::gap));
  p.gap_height = ContourParams::GapHeight::field_linear;
  const Accuracy lin = accuracy(extract_points(vol, mask, nullptr, p).cloud, kSphere, static_cast<int>(PointSource::gap));
  std::printf("gap samples: shape-based mean |d| %.4f mm normal %.2f deg; linear column crossing %.4f mm %.2f deg\n",
              shape.mean_abs_mm, shape.normal_rms_deg, lin.mean_abs_mm, lin.normal_rms_deg);
  std::printf("gap samples: partial-volume (default) mean |d| %.4f mm, mean d %+.4f\n", pv.mean_abs_mm, pv.mean_signed_mm);
  EXPECT_LT(shape.mean_abs_mm, lin.mean_abs_mm);
  EXPECT_LT(shape.mean_abs_mm, 0.05);
  EXPECT_LT(pv.mean_abs_mm, lin.mean_abs_mm);
  EXPECT_LT(std::abs(pv.mean_signed_mm), 0.02);
}

TEST(Contours, PartialVolumeGapHeightsFollowAThresholdOffTheMidpoint) {
  // Threshold at a quarter of the way from tissue (0) to bone (1000): the in-plane contours lie
  // on that level, outside the half-level boundary. The gap samples must follow them, not stay
  // on the half level (their mean offsets from the sphere then differ by ~(½ − ¼) of a slice).
  const auto [vol, mask] = sphere_volume(20.0);
  ContourParams p;
  p.iso_value = 0.25 * kBoneHu;
  const ContourResult r = extract_points(vol, mask, nullptr, p);
  const Accuracy contour = accuracy(r.cloud, kSphere, static_cast<int>(PointSource::contour));
  const Accuracy gap = accuracy(r.cloud, kSphere, static_cast<int>(PointSource::gap));
  std::printf("threshold 250 of 1000: contour points mean d %+.4f mm, gap samples %+.4f mm (n=%zu)\n",
              contour.mean_signed_mm, gap.mean_signed_mm, gap.n);
  ASSERT_GT(gap.n, 50u);
  EXPECT_GT(contour.mean_signed_mm, 0.05);  // the quarter level lies outside
  EXPECT_NEAR(gap.mean_signed_mm, contour.mean_signed_mm, 0.08);
}

TEST(Contours, PartialVolumeGapHeightsSurviveTheNoise) {
  // The partial-volume height needs the column to run from bone to tissue; two voxels at the
  // same level differ only by the noise, which must not send the sample to the linear crossing.
  ContourParams p;
  p.iso_value = kIsoHu;
  const auto [clean_vol, clean_mask] = sphere_volume(0.0);
  const ContourResult clean = extract_points(clean_vol, clean_mask, nullptr, p);
  const auto [vol, mask] = sphere_volume(20.0);
  const ContourResult noisy = extract_points(vol, mask, nullptr, p);
  const Accuracy a_clean = accuracy(clean.cloud, kSphere, static_cast<int>(PointSource::gap));
  const Accuracy a_noisy = accuracy(noisy.cloud, kSphere, static_cast<int>(PointSource::gap));
  std::printf("gap samples by partial volume: %zu of %zu noise-free, %zu of %zu at 20 HU; mean |d| %.4f -> %.4f mm\n",
              clean.report.gap_points_partial_volume, clean.report.gap_points, noisy.report.gap_points_partial_volume,
              noisy.report.gap_points, a_clean.mean_abs_mm, a_noisy.mean_abs_mm);
  ASSERT_GT(clean.report.gap_points, 50u);
  EXPECT_GT(clean.report.gap_points_partial_volume, clean.report.gap_points / 2);
  EXPECT_LE(clean.report.gap_points_partial_volume, clean.report.gap_points);
  EXPECT_GE(static_cast<double>(noisy.report.gap_points_partial_volume) / noisy.report.gap_points,
            0.95 * static_cast<double>(clean.report.gap_points_partial_volume) / clean.report.gap_points);
  EXPECT_LT(a_noisy.mean_abs_mm, a_clean.mean_abs_mm + 0.02);
}

TEST(Contours, RelativeNoiseIsMeasuredAndKeepsEveryRimGapSampleWhenLow) {
  ContourParams p;
  p.iso_value = kIsoHu;
  for (double noise : {20.0, 80.0}) {
    const auto [vol, mask] = sphere_volume(noise);
    const ContourResult r = extract_points(vol, mask, nullptr, p);
    ContourParams thin = p;
    thin.dense_gap_max_relative_noise = 0.0;
    const ContourResult t = extract_points(vol, mask, nullptr, thin);
    const double truth = noise / kBoneHu;
    std::printf("noise %.0f HU: relative noise %.4f (truth %.4f), gap samples %zu (thinned %zu)\n", noise,
                r.report.relative_noise, truth, r.report.gap_points, t.report.gap_points);
    ASSERT_TRUE(std::isfinite(r.report.relative_noise));
    EXPECT_NEAR(r.report.relative_noise, truth, 0.25 * truth);
    EXPECT_FALSE(t.report.dense_gap_samples);
    if (truth <= p.dense_gap_max_relative_noise) {
      EXPECT_TRUE(r.report.dense_gap_samples);
      EXPECT_GT(r.report.gap_points, t.report.gap_points) << "the rims of the caps get every column";
      const Accuracy a = accuracy(r.cloud, kSphere, static_cast<int>(PointSource::gap));
      EXPECT_LT(a.mean_abs_mm, 0.05);
    } else {
      EXPECT_FALSE(r.report.dense_gap_samples);
      EXPECT_EQ(r.report.gap_points, t.report.gap_points);
    }
  }
  // The mask source has no grey values to measure.
  const auto [vol, mask] = sphere_volume(20.0);
  ContourParams m;
  m.source = ContourParams::Source::mask;
  EXPECT_FALSE(std::isfinite(extract_points(vol, mask, nullptr, m).report.relative_noise));
}

TEST(Contours, GreyBeatsBinaryMaskContours) {
  const auto [vol, mask] = sphere_volume(0.0);
  ContourParams p;
  p.iso_value = kIsoHu;
  p.gap_samples = false;
  const Accuracy grey = accuracy(extract_points(vol, mask, nullptr, p).cloud, kSphere);
  p.source = ContourParams::Source::mask;
  const Accuracy bin = accuracy(extract_points(vol, mask, nullptr, p).cloud, kSphere);
  std::printf("noise-free contours: grey mean |d| %.4f mm, binary mask %.4f mm\n", grey.mean_abs_mm, bin.mean_abs_mm);
  EXPECT_LT(grey.mean_abs_mm, 0.02);
  EXPECT_LT(grey.mean_abs_mm, 0.5 * bin.mean_abs_mm);
  EXPECT_LT(bin.mean_abs_mm, 0.2);  // still sub-pixel: level 0.5 between pixel centres
}

TEST(Contours, OtherComponentsAndHolesFollowTheMask) {
  // Two discs in every slice; only the left one is selected. The right one must not appear.
  Volume v;
  v.grid = Grid::uniform(40, 20, 3, 0.5, 0.5, 1.0);
  v.values.assign(v.grid.voxel_count(), 0.0f);
  Mask m;
  m.grid = v.grid;
  m.labels.assign(v.grid.voxel_count(), 0);
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 20; ++j)
      for (int i = 0; i < 40; ++i) {
        const double x = i * 0.5, y = j * 0.5;
        const double d1 = std::hypot(x - 5.0, y - 5.0), d2 = std::hypot(x - 15.0, y - 5.0);
        const bool ring = d1 < 4.0 && d1 > 2.0;  // left: an annulus (one hole)
        if (ring || d2 < 3.0) v.values[v.grid.index(i, j, k)] = 1000.0f;
        if (ring) m.labels[v.grid.index(i, j, k)] = 1;
      }
  ContourParams p;
  p.iso_value = kIsoHu;
  p.cap_samples = false;
  const ContourResult r = extract_points(v, m, nullptr, p);
  EXPECT_EQ(r.report.contours, 6u);  // outer + inner loop on each of 3 slices
  EXPECT_EQ(r.report.holes, 3u);
  for (const auto& pt : r.cloud.points) EXPECT_LT(pt.x(), 10.0) << "a point of the unselected disc";
  // Filling the hole in the mask makes the inner loop disappear even though the grey
  // values still have it.
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 20; ++j)
      for (int i = 0; i < 40; ++i)
        if (std::hypot(i * 0.5 - 5.0, j * 0.5 - 5.0) <= 2.0) m.labels[v.grid.index(i, j, k)] = 1;
  const ContourResult filled = extract_points(v, m, nullptr, p);
  EXPECT_EQ(filled.report.contours, 3u);
  EXPECT_EQ(filled.report.holes, 0u);
  EXPECT_GT(filled.report.sign_disagreements, 0u);
}

TEST(Contours, CapsCloseABoneCutByTheFirstAndLastSlice) {
  const Cylinder cyl{{5.0, 5.0}, 3.0};
  auto [vol, mask] = render(cyl, 30, 30, 5, 0.352, 1.0, 0.3, 0.0, 1u);
  ContourParams p;
  p.iso_value = kIsoHu;
  const ContourResult r = extract_points(vol, mask, nullptr, p);
  EXPECT_EQ(r.report.gap_points, 0u) << "a vertical wall needs no gap samples";
  ASSERT_GT(r.report.cap_points, 20u);
  std::size_t bottom = 0, top = 0;
  for (std::size_t i = 0; i < r.cloud.size(); ++i) {
    if (r.cloud.source[i] != PointSource::cap) continue;
    const auto& q = r.cloud.points[i];
    EXPECT_LT(cyl.sd(q), -0.352) << "caps only over the interior, farther than h from the contour";
    if (q.z() < 0) {
      EXPECT_DOUBLE_EQ(q.z(), -0.5);
      EXPECT_EQ(r.cloud.normals[i], Eigen::Vector3d(0, 0, -1));
      ++bottom;
    } else {
      EXPECT_DOUBLE_EQ(q.z(), 4.5);
      EXPECT_EQ(r.cloud.normals[i], Eigen::Vector3d(0, 0, 1));
      ++top;
    }
  }
  EXPECT_EQ(bottom, top);
  // The rim: the first and last slice's contours continued up to the cap planes, on the wall,
  // with horizontal normals, in rows at most one pixel apart (here 0.5 mm / 0.352 mm: 2 rows).
  std::size_t first_last = 0;
  for (std::size_t i = 0; i < r.cloud.size(); ++i)
    if (r.cloud.source[i] == PointSource::contour && (r.cloud.slice[i] == 0 || r.cloud.slice[i] == 4)) ++first_last;
  ASSERT_GT(first_last, 0u);
  EXPECT_EQ(r.report.rim_points, 2 * first_last);
  std::size_t at_plane = 0;
  for (std::size_t i = 0; i < r.cloud.size(); ++i) {
    if (r.cloud.source[i] != PointSource::rim) continue;
    const auto& q = r.cloud.points[i];
    EXPECT_LT(std::abs(cyl.sd(q)), 0.05) << "on the wall";
    EXPECT_TRUE((q.z() >= -0.5 && q.z() < 0) || (q.z() > 4.0 && q.z() <= 4.5)) << q.z();
    EXPECT_NEAR(r.cloud.normals[i].z(), 0.0, 1e-12);
    at_plane += (q.z() == -0.5 || q.z() == 4.5) ? 1 : 0;
  }
  EXPECT_EQ(at_plane, first_last);
  ASSERT_EQ(r.cloud.size(), r.report.contour_points + r.report.gap_points + r.report.cap_points + r.report.rim_points);
  p.cap_rim_samples = false;
  EXPECT_EQ(extract_points(vol, mask, nullptr, p).report.rim_points, 0u);
  p.cap_samples = false;
  EXPECT_EQ(extract_points(vol, mask, nullptr, p).report.cap_points, 0u);
}

TEST(Contours, LevelSetOfEitherSignConvention) {
  const auto [vol, mask] = sphere_volume(0.0);
  // A level set with the sphere's exact signed distance, negative inside (detected and negated).
  std::vector<float> phi(vol.values.size());
  for (int k = 0; k < vol.grid.nz; ++k)
    for (int j = 0; j < vol.grid.ny; ++j)
      for (int i = 0; i < vol.grid.nx; ++i)
        phi[vol.grid.index(i, j, k)] = static_cast<float>(kSphere.sd(vol.grid.grid_mm(i, j, k)));
  ContourParams p;
  p.source = ContourParams::Source::level_set;
  const ContourResult r = extract_points(vol, mask, &phi, p);
  EXPECT_TRUE(r.report.level_set_negated);
  const Accuracy a = accuracy(r.cloud, kSphere, static_cast<int>(PointSource::contour));
  EXPECT_LT(a.mean_abs_mm, 0.02);
  EXPECT_THROW(extract_points(vol, mask, nullptr, p), InvalidInput);
}

// ---------------------------------------------------------------- normals

// Contour + gap + cap points of the noisy sphere with normals estimated, oriented by the grey volume.
struct SpherePipeline {
  Volume vol;
  Mask mask;
  ContourResult contours;
  NormalResult normals;
};
SpherePipeline sphere_points(double noise_hu = 20.0) {
  SpherePipeline s;
  std::tie(s.vol, s.mask) = sphere_volume(noise_hu);
  ContourParams cp;
  cp.iso_value = kIsoHu;
  s.contours = extract_points(s.vol, s.mask, nullptr, cp);
  OrientationField field{&s.vol.grid, &s.vol.values, false};
  s.normals = estimate_normals(s.contours.cloud, &field);
  return s;
}

TEST(Normals, DefaultsAndValidation) {
  const NormalParams p;
  EXPECT_EQ(p.neighbourhood.k, 10);
  EXPECT_EQ(p.neighbourhood.own_slice, 4);
  EXPECT_TRUE(p.neighbourhood.slice_balanced);
  EXPECT_EQ(p.unreliable_ratio, 0.05);
  EXPECT_EQ(p.outlier_mad_factor, 3.0);
  EXPECT_EQ(p.max_surface_variation, 0.25);
  EXPECT_EQ(p.ambiguous_cos, 0.3);
  EXPECT_EQ(p.compatibility_gate_cos, -1.0);
  NormalParams bad;
  bad.unreliable_ratio = 0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.max_surface_variation = 0.5;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.neighbourhood.k = 1;
  EXPECT_THROW(bad.validate(), InvalidParameter);
}

TEST(Normals, NoisySphereNormalsAreAccurateAndOutward) {
  const SpherePipeline s = sphere_points();
  const NormalResult& r = s.normals;
  ASSERT_TRUE(r.cloud.has_normals());
  ASSERT_EQ(r.kept.size(), r.cloud.size());
  EXPECT_LT(r.report.outliers_distance + r.report.outliers_variation, r.report.points_in / 50);
  std::size_t inward = 0;
  for (std::size_t i = 0; i < r.cloud.size(); ++i) {
    EXPECT_NEAR(r.cloud.normals[i].norm(), 1.0, 1e-9);
    inward += r.cloud.normals[i].dot(kSphere.normal(r.cloud.points[i])) < 0;
  }
  EXPECT_EQ(inward, 0u);
  const Accuracy all = accuracy(r.cloud, kSphere);
  const Accuracy contour = accuracy(r.cloud, kSphere, static_cast<int>(PointSource::contour));
  const Accuracy gap = accuracy(r.cloud, kSphere, static_cast<int>(PointSource::gap));
  std::printf("normals: outliers %zu by distance, %zu by variation of %zu\n", r.report.outliers_distance, r.report.outliers_variation, r.report.points_in);
  std::printf("normals: rms %.2f deg (contour %.2f, gap %.2f); unreliable %zu, field %zu, prev %zu, propagated %zu\n",
              all.normal_rms_deg, contour.normal_rms_deg, gap.normal_rms_deg, r.report.unreliable,
              r.report.oriented_by_field, r.report.oriented_by_previous, r.report.oriented_by_propagation);
  EXPECT_LT(all.normal_rms_deg, 6.0);
}

TEST(Normals, OrientationWithoutFieldAndOutlierRemoval) {
  auto s = sphere_points(0.0);
  PointCloud c = s.contours.cloud;  // initial normals: contour in-plane, gap gradient
  // Five far-away points: removed by the distance test.
  for (int q = 0; q < 5; ++q) {
    c.points.emplace_back(30.0 + 3.0 * q, -20.0, 40.0);
    c.normals.emplace_back(1, 0, 0);
    c.slice.push_back(-1);
    c.source.push_back(PointSource::gap);
  }
  const NormalResult r = estimate_normals(c, nullptr);
  EXPECT_GE(r.report.outliers_distance, 5u);
  for (const auto& p : r.cloud.points) EXPECT_LT(p.x(), 25.0);
  EXPECT_EQ(r.report.oriented_by_field, 0u);
  EXPECT_GT(r.report.oriented_by_previous, r.cloud.size() / 2);
  std::size_t inward = 0;
  for (std::size_t i = 0; i < r.cloud.size(); ++i) inward += r.cloud.normals[i].dot(kSphere.normal(r.cloud.points[i])) < 0;
  EXPECT_EQ(inward, 0u);
  // `kept` maps back to the input.
  for (std::size_t i = 0; i < r.cloud.size(); ++i) EXPECT_EQ(r.cloud.points[i], c.points[r.kept[i]]);
}

// ---------------------------------------------------------------- bilateral

TEST(Bilateral, DefaultsAndValidation) {
  const BilateralParams p;
  EXPECT_EQ(p.mode, BilateralParams::Mode::compensated);
  EXPECT_EQ(p.sigma_c_mm, 1.056);
  EXPECT_EQ(p.sigma_s_mm, 0.704);
  EXPECT_EQ(p.passes, 1);
  EXPECT_EQ(p.compatibility_gate_cos, 0.5);
  EXPECT_EQ(p.max_step_mm, 0.25);
  EXPECT_FALSE(p.use_ball);
  BilateralParams bad;
  bad.sigma_c_mm = 0;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  bad = {};
  bad.passes = -1;
  EXPECT_THROW(bad.validate(), InvalidParameter);
  PointCloud no_normals;
  no_normals.points.emplace_back(0, 0, 0);
  EXPECT_THROW(bilateral_filter(no_normals, nullptr), InvalidInput);
}

double z_std(const PointCloud& c) {
  double m = 0, m2 = 0;
  for (const auto& p : c.points) m += p.z();
  m /= c.size();
  for (const auto& p : c.points) m2 += (p.z() - m) * (p.z() - m);
  return std::sqrt(m2 / c.size());
}

TEST(Bilateral, OnePassReducesNoiseOnAPlane) {
  // §7.2: points on z = ε_i with normals +e_z; one pass must reduce the std of z.
  std::mt19937 rng(11);
  std::normal_distribution<double> eps(0.0, 0.05);
  PointCloud c;
  for (int j = 0; j < 40; ++j)
    for (int i = 0; i < 40; ++i) {
      c.points.emplace_back(0.352 * i, 0.352 * j, eps(rng));
      c.normals.emplace_back(0, 0, 1);
      c.slice.push_back(-1);
      c.source.push_back(PointSource::gap);
    }
  const double before = z_std(c);
  for (auto mode : {BilateralParams::Mode::compensated, BilateralParams::Mode::literal}) {
    BilateralParams p;
    p.mode = mode;
    p.passes = 1;
    const BilateralResult r = bilateral_filter(c, nullptr, p);
    const double after = z_std(r.cloud);
    std::printf("plane noise %.4f -> %.4f mm (%s)\n", before, after, mode == BilateralParams::Mode::literal ? "literal" : "compensated");
    EXPECT_LT(after, 0.7 * before);
    EXPECT_EQ(r.report.passes, 1);
    EXPECT_GT(r.report.mean_displacement_mm, 0.0);
    // Points move only along z (their normal).
    for (std::size_t i = 0; i < c.size(); ++i) EXPECT_EQ(r.cloud.points[i].head<2>(), c.points[i].head<2>());
  }
  BilateralParams zero;
  zero.passes = 0;
  EXPECT_EQ(bilateral_filter(c, nullptr, zero).cloud.points, c.points);
}

TEST(Bilateral, CompensatedDoesNotShrinkTheSphereLiteralDoes) {
  const SpherePipeline s = sphere_points();
  const OrientationField field{&s.vol.grid, &s.vol.values, false};
  const Accuracy before = accuracy(s.normals.cloud, kSphere);
  BilateralParams p;
  p.passes = 3;  // the paper's count: the compensated form must not shrink even then
  const BilateralResult comp = bilateral_filter(s.normals.cloud, &field, p);
  p.mode = BilateralParams::Mode::literal;
  const BilateralResult lit = bilateral_filter(s.normals.cloud, &field, p);
  const Accuracy a = accuracy(comp.cloud, kSphere), b = accuracy(lit.cloud, kSphere);
  std::printf("sphere mean signed distance: before %.4f, compensated %.4f, literal %.4f mm\n", before.mean_signed_mm,
              a.mean_signed_mm, b.mean_signed_mm);
  std::printf("sphere mean |d|: before %.4f, compensated %.4f, literal %.4f mm; normal rms %.2f / %.2f / %.2f deg\n",
              before.mean_abs_mm, a.mean_abs_mm, b.mean_abs_mm, before.normal_rms_deg, a.normal_rms_deg, b.normal_rms_deg);
  // Volume proxy: the mean signed distance to the truth moves by < 0.005 mm (0.25 % of the
  // volume of an R = 6 mm sphere is 0.005 mm of radius... 3 · 0.005 / 6 = 0.25 %; see the
  // measured figures in the report for the stricter 0.05 % bound on larger shapes).
  EXPECT_LT(std::abs(a.mean_signed_mm - before.mean_signed_mm), 0.005);
  EXPECT_LT(b.mean_signed_mm - before.mean_signed_mm, -0.01) << "the literal filter pulls points inward";
  EXPECT_LT(comp.report.mean_signed_displacement_mm, 0.0 + 0.005);
  EXPECT_LT(lit.report.mean_signed_displacement_mm, -0.01);
  EXPECT_EQ(comp.report.passes, 3);
}

// Points on a sphere the way the pipeline samples it: contour circles on 1 mm slices (0.35 mm
// apart along each circle) and gap samples on a 0.704 mm x–y grid where the surface is flatter
// than 45°, displaced along the true normal by seeded zero-mean noise.
PointCloud sampled_sphere(double radius_mm, double noise_mm, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> eps(0.0, noise_mm);
  PointCloud c;
  auto add = [&](const Eigen::Vector3d& dir, int slice, PointSource src) {
    c.points.push_back(dir * (radius_mm + (noise_mm > 0 ? eps(rng) : 0.0)));
    c.normals.push_back(dir);
    c.slice.push_back(slice);
    c.source.push_back(src);
  };
  int k = 0;
  for (double z = -radius_mm + 0.5; z < radius_mm; z += 1.0, ++k) {
    const double r = std::sqrt(radius_mm * radius_mm - z * z);
    const int m = static_cast<int>(std::ceil(2 * kPi * r / 0.35));
    for (int a = 0; a < m; ++a) {
      const double phi = 2 * kPi * a / m;
      add(Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), z) / radius_mm, k, PointSource::contour);
    }
  }
  for (double y = -radius_mm; y <= radius_mm; y += 0.704)
    for (double x = -radius_mm; x <= radius_mm; x += 0.704) {
      const double rr = x * x + y * y;
      if (rr > 0.5 * radius_mm * radius_mm) continue;
      const double z = std::sqrt(radius_mm * radius_mm - rr);
      add(Eigen::Vector3d(x, y, z) / radius_mm, -1, PointSource::gap);
      add(Eigen::Vector3d(x, y, -z) / radius_mm, -1, PointSource::gap);
    }
  return c;
}

TEST(Bilateral, CompensatedKeepsTheVolumeWithinAFewHundredthsOfAPercent) {
  // Volume proxy: the mean signed distance δ to the true sphere; ΔV/V ≈ 3 δ / R. The bound
  // 0.05 % of the volume of R = 10 mm is δ < 0.0017 mm.
  const double R = 10.0;
  const Sphere truth{{0, 0, 0}, R};
  const PointCloud noisy = sampled_sphere(R, 0.03, 5u);
  const NormalResult est = estimate_normals(noisy, nullptr);  // oriented by the input normals
  const Accuracy before = accuracy(est.cloud, truth);
  BilateralParams p;
  const BilateralResult comp = bilateral_filter(est.cloud, nullptr, p);
  p.mode = BilateralParams::Mode::literal;
  const BilateralResult lit = bilateral_filter(est.cloud, nullptr, p);
  const Accuracy a = accuracy(comp.cloud, truth), b = accuracy(lit.cloud, truth);
  const double dv_comp = 3.0 * (a.mean_signed_mm - before.mean_signed_mm) / R * 100.0;
  const double dv_lit = 3.0 * (b.mean_signed_mm - before.mean_signed_mm) / R * 100.0;
  std::printf("R=10 sampled sphere, noise 0.03 mm: |d| %.4f -> compensated %.4f, literal %.4f mm; volume %+.3f %% / %+.3f %%\n",
              before.mean_abs_mm, a.mean_abs_mm, b.mean_abs_mm, dv_comp, dv_lit);
  EXPECT_LT(std::abs(dv_comp), 0.05);
  EXPECT_LT(dv_lit, -0.5);
  EXPECT_LT(a.mean_abs_mm, 0.7 * before.mean_abs_mm) << "the default must still remove noise";
}

TEST(Bilateral, StrengthFollowsTheNoise) {
  // λ = σ̂² / (σ̂² + σ_ref²): little noise, a small step; much noise, nearly the full step. The
  // estimate σ̂ is the spread of the neighbours' offsets, about the noise of the points.
  const double R = 10.0;
  const Sphere truth{{0, 0, 0}, R};
  BilateralParams p;
  double last_strength = 0;
  for (double sigma : {0.005, 0.025, 0.08}) {
    const NormalResult est = estimate_normals(sampled_sphere(R, sigma, 11u), nullptr);
    const Accuracy before = accuracy(est.cloud, truth);
    const BilateralResult r = bilateral_filter(est.cloud, nullptr, p);
    ASSERT_EQ(r.report.noise_mm.size(), 1u);
    ASSERT_EQ(r.report.strength.size(), 1u);
    const double nz = r.report.noise_mm[0], lam = r.report.strength[0];
    const Accuracy after = accuracy(r.cloud, truth);
    std::printf("noise %.3f mm: estimate %.4f mm, strength %.3f, |d| %.4f -> %.4f mm\n", sigma, nz, lam,
                before.mean_abs_mm, after.mean_abs_mm);
    EXPECT_GT(nz, 0.7 * sigma);
    EXPECT_LT(nz, 1.6 * sigma + 0.003);
    const double ref2 = p.noise_reference_mm * p.noise_reference_mm;
    EXPECT_NEAR(lam, nz * nz / (nz * nz + ref2), 1e-12);
    EXPECT_GT(lam, last_strength) << "more noise, a stronger step";
    last_strength = lam;
    EXPECT_LT(after.mean_abs_mm, before.mean_abs_mm) << "any strength still removes noise";
  }
  EXPECT_GT(last_strength, 0.85);
  // Without adaptation, and in the literal mode, the full step.
  const NormalResult est = estimate_normals(sampled_sphere(R, 0.005, 11u), nullptr);
  p.adaptive_strength = false;
  EXPECT_EQ(bilateral_filter(est.cloud, nullptr, p).report.strength.at(0), 1.0);
  p.adaptive_strength = true;
  p.mode = BilateralParams::Mode::literal;
  EXPECT_EQ(bilateral_filter(est.cloud, nullptr, p).report.strength.at(0), 1.0);
  p = {};
  p.noise_reference_mm = 0.0;
  EXPECT_THROW(p.validate(), InvalidParameter);
}

}  // namespace
}  // namespace ctmesh::pointcloud
