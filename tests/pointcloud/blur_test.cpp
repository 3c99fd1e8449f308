// Stage F2 (pointcloud/blur.h): the outward shift σ² H. On point sets of known curvature the
// shift must be σ²/R on a sphere, σ²/2R on a cylinder and 0 on a plane; image noise in the
// positions must not turn into a noisy shift; σ = 0 changes nothing. The whole pipeline on a
// phantom imaged through a Gaussian PSF is tested in tests/pipeline (BlurredPhantom.*).

#include "pointcloud/blur.h"

#include "core/errors.h"
#include "support/params_check.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace ctmesh::pointcloud {
namespace {

// Points on contour rings like a CT slice stack: rings every `dz` mm, about one point per
// `ds` mm along each ring; `radius_at(z)` is the ring radius (sphere or cylinder), normals exact.
PointCloud rings(double dz, double ds, double z0, double z1, double (*radius_at)(double), double (*nz_at)(double)) {
  PointCloud c;
  for (double z = z0; z <= z1 + 1e-9; z += dz) {
    const double r = radius_at(z);
    if (!(r > 0)) continue;
    const int n = std::max(8, static_cast<int>(std::lround(2 * M_PI * r / ds)));
    const double nz = nz_at(z), nr = std::sqrt(std::max(0.0, 1 - nz * nz));
    for (int i = 0; i < n; ++i) {
      const double a = 2 * M_PI * i / n;
      c.points.emplace_back(r * std::cos(a), r * std::sin(a), z);
      c.normals.emplace_back(nr * std::cos(a), nr * std::sin(a), nz);
      c.slice.push_back(0);
      c.source.push_back(PointSource::contour);
    }
  }
  return c;
}

constexpr double kR = 8.0;
double sphere_r(double z) { return std::sqrt(std::max(0.0, kR * kR - z * z)); }
double sphere_nz(double z) { return z / kR; }
double cylinder_r(double) { return kR; }
double cylinder_nz(double) { return 0.0; }

TEST(Blur, DefaultsAndValidation) {
  BlurParams p;
  EXPECT_EQ(p.psf_sigma_mm, 0.0);
  EXPECT_NO_THROW(p.validate());
  const auto bad = [](void (*set)(BlurParams&)) {
    BlurParams q;
    set(q);
    return q;
  };
  test::expect_invalid_field(bad([](BlurParams& q) { q.psf_sigma_mm = -0.1; }), "psf_sigma_mm");
  test::expect_invalid_field(bad([](BlurParams& q) { q.fit_radius_mm = 0; }), "fit_radius_mm");
  test::expect_invalid_field(bad([](BlurParams& q) { q.compatibility_cos = 1; }), "compatibility_cos");
  test::expect_invalid_field(bad([](BlurParams& q) { q.max_shift_mm = 0; }), "max_shift_mm");
  test::expect_invalid_field(bad([](BlurParams& q) { q.psf_sigma_axial_mm = NAN; }), "psf_sigma_axial_mm");
  test::expect_invalid_field(bad([](BlurParams& q) { q.slice_thickness_mm = -1; }), "slice_thickness_mm");
  EXPECT_EQ(p.slice_thickness_mm, 0.0);

  PsfEstimateParams e;
  EXPECT_NO_THROW(e.validate());
  const auto bad_e = [](void (*set)(PsfEstimateParams&)) {
    PsfEstimateParams q;
    set(q);
    return q;
  };
  test::expect_invalid_field(bad_e([](PsfEstimateParams& q) { q.half_length_mm = 0; }), "half_length_mm");
  test::expect_invalid_field(bad_e([](PsfEstimateParams& q) { q.max_profiles = 0; }), "max_profiles");
  test::expect_invalid_field(bad_e([](PsfEstimateParams& q) { q.min_contrast = -1; }), "min_contrast");
  test::expect_invalid_field(bad_e([](PsfEstimateParams& q) { q.in_plane_max_nz = 0; }), "in_plane_max_nz");
}

TEST(Blur, SphereMovesOutBySigmaSquaredOverRadius) {
  const PointCloud c = rings(1.0, 0.352, -6.0, 6.0, sphere_r, sphere_nz);  // away from the poles
  BlurParams p;
  p.psf_sigma_mm = 0.5;
  const BlurResult r = compensate_blur(c, p);
  ASSERT_TRUE(r.report.run);
  EXPECT_EQ(r.report.fits_failed, 0u);
  const double expected = 0.25 / kR;  // σ² H, H = 1/R
  for (std::size_t i = 0; i < c.size(); ++i) {
    const double shift = (r.cloud.points[i] - c.points[i]).dot(c.normals[i]);
    // A quadric fitted over 2–3 mm of a sphere of radius 8 mm is off in H by about 3 %
    // (*measured*; 0.001 mm of shift); the end rings have one-sided neighbourhoods (9 % low
    // with the 2 mm default).
    ASSERT_NEAR(shift, expected, (std::abs(c.points[i].z()) <= 4.0 ? 0.045 : 0.10) * expected) << i;
    ASSERT_NEAR((r.cloud.points[i] - c.points[i]).norm(), std::abs(shift), 1e-12);  // along the normal only
  }
  EXPECT_NEAR(r.report.mean_curvature_mean_per_mm, 1.0 / kR, 0.05 / kR);
  EXPECT_EQ(r.cloud.normals, c.normals);
}

TEST(Blur, CylinderMovesHalfAsMuchAndPlaneNotAtAll) {
  const PointCloud cyl = rings(1.0, 0.352, -10.0, 10.0, cylinder_r, cylinder_nz);
  BlurParams p;
  p.psf_sigma_mm = 0.5;
  const BlurResult r = compensate_blur(cyl, p);
  const double expected = 0.25 / (2 * kR);
  for (std::size_t i = 0; i < cyl.size(); ++i)
    ASSERT_NEAR((r.cloud.points[i] - cyl.points[i]).dot(cyl.normals[i]), expected, 0.05 * expected) << i;

  PointCloud plane;
  for (int i = -20; i <= 20; ++i)
    for (int k = -5; k <= 5; ++k) {
      plane.points.emplace_back(0.352 * i, 0.0, 1.0 * k);
      plane.normals.emplace_back(0.0, 1.0, 0.0);
    }
  const BlurResult q = compensate_blur(plane, p);
  for (std::size_t i = 0; i < plane.size(); ++i) ASSERT_NEAR((q.cloud.points[i] - plane.points[i]).norm(), 0.0, 1e-9);
}

// Anisotropic blur Σ = diag(σ², σ², σa²): a shift of ½ tr(Σ_t II). On a sphere the equator's
// tangent plane holds the slice axis, ½(σ² + σa²)/R; at the poles it does not, σ²/R. On a
// cylinder along the slice axis the axial σ meets no curvature: σ²/2R as when isotropic.
TEST(Blur, AxialSigmaActsWhereTheSliceAxisIsTangentAndCurved) {
  BlurParams p;
  p.psf_sigma_mm = 0.5;
  p.psf_sigma_axial_mm = 1.0;
  const PointCloud sph = rings(0.5, 0.352, -kR, kR, sphere_r, sphere_nz);
  const BlurResult r = compensate_blur(sph, p);
  EXPECT_NEAR(r.report.psf_sigma_axial_mm, 1.0, 0);
  // The meridian tangent has slice-axis component sqrt(1 - nz²): shift ½(2σ² + (σa² - σ²)(1 - nz²))/R.
  std::size_t equator = 0, high = 0;
  for (std::size_t i = 0; i < sph.size(); ++i) {
    const double nz = std::abs(sph.normals[i].z()), shift = (r.cloud.points[i] - sph.points[i]).dot(sph.normals[i]);
    if (std::abs(sph.points[i].z()) > 5.5) continue;  // near the poles: one-sided neighbourhoods
    const double expected = 0.5 * (2 * 0.25 + (1.0 - 0.25) * (1 - nz * nz)) / kR;
    ASSERT_NEAR(shift, expected, 0.06 * expected) << i << " nz " << nz;
    if (nz < 0.15) ++equator;
    if (nz > 0.6) ++high;
  }
  EXPECT_GT(equator, 100u);
  EXPECT_GT(high, 10u);
  const PointCloud cyl = rings(1.0, 0.352, -10.0, 10.0, cylinder_r, cylinder_nz);
  const BlurResult q = compensate_blur(cyl, p);
  for (std::size_t i = 0; i < cyl.size(); ++i)
    ASSERT_NEAR((q.cloud.points[i] - cyl.points[i]).dot(cyl.normals[i]), 0.25 / (2 * kR), 0.05 * 0.25 / (2 * kR)) << i;
}

// The slice profile alone (no PSF): a box of width w along the slice axis acts like an axial
// variance w²/12, so on the sphere the shift is ½ (w²/12)(1 − nz²)/R: largest at the equator,
// where the slice axis is a tangent of curvature 1/R, and none at the poles. With a PSF as well
// the two axial variances add.
TEST(Blur, SliceProfileAddsTheBoxVarianceAlongTheSliceAxis) {
  BlurParams p;
  p.slice_thickness_mm = 1.2;
  const PointCloud sph = rings(0.5, 0.352, -kR, kR, sphere_r, sphere_nz);
  const BlurResult r = compensate_blur(sph, p);
  EXPECT_TRUE(r.report.run);
  EXPECT_NEAR(r.report.sigma_axial_total_mm, 1.2 / std::sqrt(12.0), 1e-12);
  const double var = 1.2 * 1.2 / 12;
  std::size_t equator = 0;
  for (std::size_t i = 0; i < sph.size(); ++i) {
    if (std::abs(sph.points[i].z()) > 5.5) continue;  // near the poles: one-sided neighbourhoods
    const double nz = std::abs(sph.normals[i].z()), shift = (r.cloud.points[i] - sph.points[i]).dot(sph.normals[i]);
    const double expected = 0.5 * var * (1 - nz * nz) / kR;
    // 6 % of the equator's shift: the shift is averaged over the 3 mm fit neighbourhood.
    ASSERT_NEAR(shift, expected, 0.06 * 0.5 * var / kR) << i << " nz " << nz;
    if (nz < 0.15) ++equator;
  }
  EXPECT_GT(equator, 100u);
  p.psf_sigma_mm = 0.5;
  p.psf_sigma_axial_mm = 0.6;
  const BlurResult both = compensate_blur(sph, p);
  EXPECT_NEAR(both.report.sigma_axial_total_mm, std::sqrt(0.36 + var), 1e-12);
  for (std::size_t i = 0; i < sph.size(); ++i) {
    if (std::abs(sph.points[i].z()) > 5.5) continue;
    const double nz = std::abs(sph.normals[i].z()), shift = (both.cloud.points[i] - sph.points[i]).dot(sph.normals[i]);
    const double expected = 0.5 * (2 * 0.25 + (0.36 + var - 0.25) * (1 - nz * nz)) / kR;
    ASSERT_NEAR(shift, expected, 0.06 * expected) << i << " nz " << nz;
  }
}

// The grid-dependent parts: the fit covers 3 pixels and 1.5 slice steps on coarse grids, the
// slice thickness defaults to the mean slice step, a given one is kept, and none without the
// slice profile.
TEST(Blur, ParamsForGridWidenTheFitAndTakeTheSliceStep) {
  const Grid coarse = Grid::uniform(8, 8, 8, 3.2, 3.2, 1.5), fine = Grid::uniform(8, 8, 8, 0.352, 0.352, 1.0);
  const BlurParams c = blur_params_for_grid({}, coarse, true);
  EXPECT_DOUBLE_EQ(c.fit_radius_mm, 9.6);
  EXPECT_DOUBLE_EQ(c.slice_thickness_mm, 1.5);
  const BlurParams f = blur_params_for_grid({}, fine, true);
  EXPECT_DOUBLE_EQ(f.fit_radius_mm, 2.0);  // the default: more than 3 pixels and 1.5 slices
  EXPECT_DOUBLE_EQ(blur_params_for_grid({}, Grid::uniform(8, 8, 8, 0.98, 0.98, 2.0), true).fit_radius_mm, 3.0);
  EXPECT_DOUBLE_EQ(f.slice_thickness_mm, 1.0);
  BlurParams given;
  given.slice_thickness_mm = 2.0;
  EXPECT_DOUBLE_EQ(blur_params_for_grid(given, fine, true).slice_thickness_mm, 2.0);
  EXPECT_DOUBLE_EQ(blur_params_for_grid(given, fine, false).slice_thickness_mm, 0.0);
}

// A volume of a cylinder (radius 8 mm, along the slice axis) blurred analytically with a
// Gaussian of σ (its edge profile is Φ(-(r - R)/σ) to within 0.5 % at this radius), sampled at
// 0.352 × 0.352 × 1.0 mm; points on the surface with exact normals.
struct BlurredCylinder {
  Volume volume;
  PointCloud cloud;
};
BlurredCylinder blurred_cylinder(double sigma, double contrast, double noise_hu) {
  BlurredCylinder b;
  const int n = 64, nz = 12;
  b.volume.grid = Grid::uniform(n, n, nz, 0.352, 0.352, 1.0);
  b.volume.values.resize(b.volume.grid.voxel_count());
  const double c = 0.352 * (n - 1) / 2;
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, noise_hu);
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const double r = std::hypot(0.352 * i - c, 0.352 * j - c);
        const double v = 40 + contrast * 0.5 * std::erfc((r - kR) / (std::sqrt(2.0) * sigma)) + noise(rng);
        b.volume.values[b.volume.grid.index(i, j, k)] = static_cast<float>(v);
      }
  for (int k = 2; k < nz - 2; ++k)
    for (int a = 0; a < 120; ++a) {
      const double t = 2 * M_PI * (a + 0.37 * k) / 120;
      b.cloud.points.emplace_back(c + kR * std::cos(t), c + kR * std::sin(t), 1.0 * k);
      b.cloud.normals.emplace_back(std::cos(t), std::sin(t), 0.0);
      b.cloud.slice.push_back(k);
      b.cloud.source.push_back(PointSource::contour);
    }
  return b;
}

TEST(PsfEstimate, RecoversTheSigmaOfABlurredEdge) {
  for (double sigma : {0.4, 0.7}) {
    const BlurredCylinder b = blurred_cylinder(sigma, 1160, 20);
    const PsfEstimate e = estimate_psf(b.volume, b.cloud);
    ASSERT_TRUE(e.ok) << sigma;
    EXPECT_EQ(e.profiles, b.cloud.size());
    EXPECT_EQ(e.fitted, b.cloud.size());  // every profile converges on a clean edge
    EXPECT_NEAR(e.sigma_mm, sigma, 0.03 * sigma) << sigma;
    EXPECT_LT(e.sigma_mad_mm, 0.05 * sigma);
    // The slice box (1 mm) replaces the pixel's (0.352 mm) along the slice axis.
    EXPECT_NEAR(e.sigma_axial_mm, std::sqrt(e.sigma_mm * e.sigma_mm + (1.0 - 0.352 * 0.352) / 12), 1e-12);
  }
}

TEST(PsfEstimate, RefusesFlatProfilesAndCloudsWithoutNormals) {
  BlurredCylinder b = blurred_cylinder(0.5, 50, 20);  // contrast 50 < min_contrast 100
  EXPECT_FALSE(estimate_psf(b.volume, b.cloud).ok);
  b = blurred_cylinder(0.03, 1160, 20);  // sharper than the pixel: not resolved
  const PsfEstimate sharp = estimate_psf(b.volume, b.cloud);
  EXPECT_FALSE(sharp.ok);
  EXPECT_FALSE(sharp.resolved);
  b = blurred_cylinder(0.5, 1160, 20);
  EXPECT_TRUE(estimate_psf(b.volume, b.cloud).resolved);
  PsfEstimateParams p;
  p.in_plane_max_nz = 0.01;
  for (auto& nrm : b.cloud.normals) nrm = Eigen::Vector3d(nrm.x(), nrm.y(), 0.5).normalized();  // not in-plane
  EXPECT_FALSE(estimate_psf(b.volume, b.cloud, p).ok);
  b.cloud.normals.clear();
  EXPECT_FALSE(estimate_psf(b.volume, b.cloud).ok);
}

TEST(Blur, NoisyPositionsGiveASmoothShift) {
  PointCloud c = rings(1.0, 0.352, -6.0, 6.0, sphere_r, sphere_nz);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.02);  // about grey-contour noise at 20-60 HU
  for (std::size_t i = 0; i < c.size(); ++i) c.points[i] += noise(rng) * c.normals[i];
  BlurParams p;
  p.psf_sigma_mm = 0.5;
  const BlurResult r = compensate_blur(c, p);
  double sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const double s = (r.cloud.points[i] - c.points[i]).dot(c.normals[i]);
    sum += s;
    sum2 += s * s;
  }
  const double n = static_cast<double>(c.size()), mean = sum / n, sd = std::sqrt(std::max(0.0, sum2 / n - mean * mean));
  EXPECT_NEAR(mean, 0.25 / kR, 0.07 * 0.25 / kR);
  EXPECT_LT(sd, 0.2 * 0.25 / kR);  // the shift varies far less than the 0.02 mm noise
}

TEST(Blur, ZeroSigmaChangesNothingAndNormalsAreRequired) {
  PointCloud c = rings(1.0, 0.352, -6.0, 6.0, sphere_r, sphere_nz);
  const BlurResult r = compensate_blur(c, {});
  EXPECT_FALSE(r.report.run);
  EXPECT_EQ(r.cloud.points, c.points);
  c.normals.clear();
  BlurParams p;
  p.psf_sigma_mm = 0.5;
  EXPECT_THROW(compensate_blur(c, p), InvalidInput);
}

TEST(Blur, ShiftIsClamped) {
  const PointCloud c = rings(1.0, 0.352, -6.0, 6.0, sphere_r, sphere_nz);
  BlurParams p;
  p.psf_sigma_mm = 2.0;  // σ²/R = 0.5 mm
  p.max_shift_mm = 0.1;
  const BlurResult r = compensate_blur(c, p);
  EXPECT_EQ(r.report.shifts_clamped, c.size());
  EXPECT_NEAR(r.report.max_abs_shift_mm, 0.1, 1e-12);
}

}  // namespace
}  // namespace ctmesh::pointcloud
