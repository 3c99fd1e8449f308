// Stage H0 (imagefit/image_fit.h): the surface fitted to the grey values through the imaging
// model. Phantoms imaged through a Gaussian PSF, meshed by marching cubes at the mid-value (the
// blurred edge, inside the true surface where it is curved or thin): the fit must bring the
// surface back onto the analytic truth, leave what it cannot judge alone, and give the same
// bytes at any thread count.

#include "imagefit/image_fit.h"

#include "check/measures.h"
#include "core/errors.h"
#include "io/read_volume.h"
#include "mc/marching_cubes.h"
#include "phantom/phantom.h"
#include "support/params_check.h"
#include "support/test_paths.h"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>

namespace ctmesh::imagefit {
namespace {

struct Imaged {
  phantom::PhantomResult ph;
  TriangleMesh mesh;  // marching cubes at the mid-value, grid frame
  double sigma_mm, sigma_axial_mm;
};

// The phantom imaged like CT (PSF σ 0.5 mm, 1 mm slices), its mid-value MC mesh, and the
// edge's blur as the model sees it: the PSF with the pixel's box in-plane and the slice's along z.
Imaged image(phantom::Shape shape, double noise_hu, std::uint64_t seed) {
  phantom::PhantomParams p = phantom::realistic_imaging();
  p.shape = shape.kind();
  p.dims = shape.dims();
  p.noise_hu = noise_hu;
  p.seed = seed;
  Imaged im{phantom::make_phantom(p), {}, 0, 0};
  mc::McParams mp;
  mp.threshold = 0.5 * (p.bone_hu + p.tissue_hu);
  im.mesh = mc::marching_cubes(im.ph.volume, mp).mesh;
  const double px = p.spacing_mm[0], w = p.spacing_mm[2];
  im.sigma_mm = std::sqrt(p.psf_sigma_mm * p.psf_sigma_mm + px * px / 12);
  im.sigma_axial_mm = std::sqrt(p.psf_sigma_mm * p.psf_sigma_mm + w * w / 12);
  return im;
}

struct Distances {
  double mean_signed = 0, mean_abs = 0, max_abs = 0;
  double normal_rms_deg = 0;  // area-weighted angle between face normals and the truth's
};
// Signed distance to the truth over the mesh's faces, by area: at the edge midpoints of each
// face (exact for a distance that varies quadratically over the face).
Distances to_truth(const TriangleMesh& m, const phantom::PhantomResult& ph) {
  Distances d;
  double total = 0;
  for (const auto& f : m.triangles) {
    const Eigen::Vector3d& a = m.vertices[static_cast<std::size_t>(f[0])];
    const Eigen::Vector3d& b = m.vertices[static_cast<std::size_t>(f[1])];
    const Eigen::Vector3d& c = m.vertices[static_cast<std::size_t>(f[2])];
    const double area = 0.5 * (b - a).cross(c - a).norm();
    for (const Eigen::Vector3d& q : {Eigen::Vector3d(0.5 * (a + b)), Eigen::Vector3d(0.5 * (b + c)), Eigen::Vector3d(0.5 * (c + a))}) {
      const double s = ph.truth.signed_distance_mm(ph.volume.grid.to_lps(q));
      d.mean_signed += area * s / 3;
      d.mean_abs += area * std::abs(s) / 3;
      d.max_abs = std::max(d.max_abs, std::abs(s));
    }
    const Eigen::Vector3d n = ph.volume.grid.axes * (b - a).cross(c - a).normalized();
    const Eigen::Vector3d centroid = ph.volume.grid.to_lps((a + b + c) / 3);
    const double angle = std::acos(std::clamp(n.dot(ph.truth.normal(ph.truth.closest_point(centroid))), -1.0, 1.0));
    d.normal_rms_deg += area * angle * angle;
    total += area;
  }
  d.mean_signed /= total;
  d.mean_abs /= total;
  d.normal_rms_deg = std::sqrt(d.normal_rms_deg / total) * 180 / M_PI;
  return d;
}

// The stage's parameters for the phantom's blur. Marching cubes leaves slivers everywhere (ρ
// far below 0.3), which the shape guard would hold in place: off here (the pipeline's meshes
// start above it).
ImageFitParams params_for(const Imaged& im) {
  ImageFitParams p;
  p.sigma_mm = im.sigma_mm;
  p.sigma_axial_mm = im.sigma_axial_mm;
  p.min_radius_ratio = 0;
  return p;
}

TEST(ImageFit, DefaultsAndValidation) {
  ImageFitParams p;
  EXPECT_EQ(p.sigma_mm, 0.0);
  EXPECT_EQ(p.relax_passes, 5);
  EXPECT_NO_THROW(p.validate());
  const auto bad = [](void (*set)(ImageFitParams&)) {
    ImageFitParams q;
    set(q);
    return q;
  };
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.sigma_mm = -1; }), "sigma_mm");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.sigma_axial_mm = NAN; }), "sigma_axial_mm");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.iterations = 0; }), "iterations");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.solver_iterations = 0; }), "solver_iterations");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.smoothness = -1; }), "smoothness");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.damping = -1; }), "damping");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.max_shift_mm = 0; }), "max_shift_mm");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.band_sigmas = 0; }), "band_sigmas");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.fine_step_mm = -1; }), "fine_step_mm");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.min_radius_ratio = 1; }), "min_radius_ratio");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.relax_passes = -1; }), "relax_passes");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.irregular_weight = 0; }), "irregular_weight");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.regular_edge_tolerance = 0; }), "regular_edge_tolerance");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.roughness_passes = -1; }), "roughness_passes");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.max_fine_cells = 0; }), "max_fine_cells");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.foreign_above = INFINITY; }), "foreign_above");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.tissue_level = 40; }), "bone_level");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.bone_level = -INFINITY; }), "bone_level");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.region_mm = 0; }), "region_mm");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.min_region_voxels = 0; }), "min_region_voxels");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.max_level_spread = 0; }), "max_level_spread");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.max_level_offset = 0; }), "max_level_offset");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.max_noise_ratio = 0.5; }), "max_noise_ratio");
  test::expect_invalid_field(bad([](ImageFitParams& q) { q.max_volume_change = 0; }), "max_volume_change");
  // The model check's documented defaults.
  EXPECT_EQ(p.region_mm, 16.0);
  EXPECT_EQ(p.min_region_voxels, 200u);
  EXPECT_EQ(p.max_level_spread, 0.15);
  EXPECT_EQ(p.max_level_offset, 0.15);
  EXPECT_EQ(p.max_noise_ratio, 2.0);
  EXPECT_EQ(p.max_volume_change, 0.05);
}

// A rod of radius 0.75 mm: the blurred profile across it peaks below the bone level, so the
// mid-value surface comes out far inside; the fit, given the levels, must put it back.
TEST(ImageFit, ThinRodComesBackToItsRadius) {
  const Imaged im = image(phantom::Shape::capsule(0.75, 5.0), 0.0, 1);
  const Distances before = to_truth(im.mesh, im.ph);
  ImageFitParams p = params_for(im);
  p.tissue_level = 40;
  p.bone_level = 1200;
  p.max_volume_change = 10.0;  // a rod alone: its mid-value surface encloses a third of it (+208 % measured)
  const ImageFitResult fit = fit_to_image(im.mesh, im.ph.volume, p);
  ASSERT_TRUE(fit.report.run) << fit.report.skipped_because;
  const Distances after = to_truth(fit.mesh, im.ph);
  EXPECT_LT(before.mean_signed, -0.10) << "the premise: MC at the mid-value is inside";
  EXPECT_LT(std::abs(after.mean_signed), 0.03) << "before " << before.mean_signed;
  EXPECT_LT(after.mean_abs, 0.5 * before.mean_abs);
  EXPECT_LT(fit.report.rms_residual_after, 0.5 * fit.report.rms_residual_before);
  EXPECT_FALSE(fit.report.levels_fitted);
  EXPECT_EQ(fit.mesh.triangles, im.mesh.triangles);
}

// A sphere of radius 5 mm under 60 HU noise: the blur puts the mid-value σ²/R = 0.05 mm inside.
TEST(ImageFit, NoisySphereMovesOutByTheBlurShift) {
  const Imaged im = image(phantom::Shape::sphere(5.0), 60.0, 2);
  const Distances before = to_truth(im.mesh, im.ph);
  const ImageFitResult fit = fit_to_image(im.mesh, im.ph.volume, params_for(im));
  ASSERT_TRUE(fit.report.run) << fit.report.skipped_because;
  const Distances after = to_truth(fit.mesh, im.ph);
  EXPECT_LT(before.mean_signed, -0.03);
  EXPECT_LT(std::abs(after.mean_signed), 0.015) << "before " << before.mean_signed;
  EXPECT_LT(after.mean_abs, 0.6 * before.mean_abs);
  // The roughness penalty acts on the surface: the marching-cubes noise goes as well.
  EXPECT_LT(after.normal_rms_deg, 0.7 * before.normal_rms_deg);  // 16.0 -> 10.3 deg measured
  EXPECT_TRUE(fit.report.levels_fitted);
  EXPECT_NEAR(fit.report.bone_contrast, 1160.0, 60.0);
  EXPECT_NEAR(fit.report.tissue_level, 40.0, 20.0);
}

// The shape guard: no step takes a face below min_radius_ratio unless it was below before (and
// then not below what it had). Without the guard the same fit spoils faces.
TEST(ImageFit, NoFaceIsSpoiledBelowTheRadiusRatioBound) {
  const Imaged im = image(phantom::Shape::sphere(5.0), 60.0, 2);
  ImageFitParams p = params_for(im);
  std::size_t spoiled[2] = {0, 0};
  for (int guard = 0; guard < 2; ++guard) {
    p.min_radius_ratio = guard ? 0.3 : 0.0;
    const ImageFitResult fit = fit_to_image(im.mesh, im.ph.volume, p);
    ASSERT_TRUE(fit.report.run);
    for (const auto& f : im.mesh.triangles) {
      const auto at = [&](const TriangleMesh& m, int k) { return m.vertices[static_cast<std::size_t>(f[static_cast<std::size_t>(k)])]; };
      const double before = check::radius_ratio(at(im.mesh, 0), at(im.mesh, 1), at(im.mesh, 2));
      const double after = check::radius_ratio(at(fit.mesh, 0), at(fit.mesh, 1), at(fit.mesh, 2));
      if (after < std::min(0.3, before) - 1e-12) ++spoiled[guard];
    }
    if (guard) {
      EXPECT_GT(fit.report.vertices_held + fit.report.vertices_relaxed, 0u);
    }
  }
  EXPECT_GT(spoiled[0], 0u) << "the premise: the unguarded fit spoils faces";
  EXPECT_EQ(spoiled[1], 0u);
}

// The glide: where the fit moves a thin rod's tip out, the tip's triangles stretch; held back
// (the shape guard), the tip stays short, while gliding in their tangent planes the vertices even
// them out and the tip comes out. Measured: deepest vertex −0.205 mm with 113 vertex moves held,
// −0.085 mm with none held (13 glides); no face spoiled either way.
TEST(ImageFit, ThinTipsGlideInsteadOfBeingHeldBack) {
  const Imaged im = image(phantom::Shape::capsule(0.75, 5.0), 0.0, 1);
  ImageFitParams p = params_for(im);
  p.tissue_level = 40;
  p.bone_level = 1200;
  p.min_radius_ratio = 0.3;  // on the MC mesh's faces above it
  p.max_volume_change = 10.0;  // a rod alone (see ThinRodComesBackToItsRadius)
  double deepest[2] = {0, 0};
  std::size_t held[2] = {0, 0}, spoiled[2] = {0, 0};
  for (int glide = 0; glide < 2; ++glide) {
    p.relax_passes = glide ? 5 : 0;
    const ImageFitResult fit = fit_to_image(im.mesh, im.ph.volume, p);
    ASSERT_TRUE(fit.report.run);
    for (const auto& v : fit.mesh.vertices)
      deepest[glide] = std::min(deepest[glide], im.ph.truth.signed_distance_mm(im.ph.volume.grid.to_lps(v)));
    for (const auto& f : im.mesh.triangles) {
      const auto at = [&](const TriangleMesh& m, int k) { return m.vertices[static_cast<std::size_t>(f[static_cast<std::size_t>(k)])]; };
      if (check::radius_ratio(at(fit.mesh, 0), at(fit.mesh, 1), at(fit.mesh, 2)) <
          std::min(0.3, check::radius_ratio(at(im.mesh, 0), at(im.mesh, 1), at(im.mesh, 2))) - 1e-12)
        ++spoiled[glide];
    }
    held[glide] = fit.report.vertices_held;
    EXPECT_EQ(fit.report.vertices_relaxed > 0, glide == 1);
  }
  EXPECT_GT(held[0], 50u) << "the premise: the guard holds the tip back";
  EXPECT_LT(held[1], held[0] / 4);
  EXPECT_GT(deepest[1], deepest[0] + 0.08) << "held " << deepest[0] << ", gliding " << deepest[1];
  EXPECT_EQ(spoiled[0], 0u);
  EXPECT_EQ(spoiled[1], 0u);
}

// Two shells, each on its own fine grid: next to the blurred sphere, a small ball where the
// image holds tissue only. The sphere must come out as alone; the ball must shrink (the image
// has no bone for it).
TEST(ImageFit, EveryShellIsImagedOnItsOwnGrid) {
  const Imaged im = image(phantom::Shape::sphere(5.0), 0.0, 5);
  phantom::PhantomParams bp;
  bp.shape = phantom::ShapeKind::sphere;
  bp.dims.radius_mm = 1.5;
  bp.noise_hu = 0;
  const phantom::PhantomResult ball = phantom::make_phantom(bp);
  mc::McParams mp;
  mp.threshold = 620;
  const TriangleMesh small = mc::marching_cubes(ball.volume, mp).mesh;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& v : small.vertices) centre += v;
  centre /= static_cast<double>(small.vertices.size());
  // In a corner of the sphere's grid, 4 mm of tissue from the sphere's surface.
  const Grid& g = im.ph.volume.grid;
  const Eigen::Vector3d corner(2.5, 2.5, 0.5 * (g.slice_z_mm.front() + g.slice_z_mm.back()));
  TriangleMesh both = im.mesh;
  const int offset = static_cast<int>(both.vertices.size());
  for (const auto& v : small.vertices) both.vertices.push_back(v - centre + corner);
  for (const auto& t : small.triangles) both.triangles.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  ImageFitParams p = params_for(im);
  p.tissue_level = 40;
  p.bone_level = 1200;
  // The ball's mesh lies over bare tissue, where the model check (RunsOnlyWhereTheModelFits)
  // rightly refuses the region it shares with the sphere; it is loosened here as far as it goes,
  // since this test is about the shells' grids.
  p.max_level_spread = 1.0;
  p.max_level_offset = 1.0;
  p.max_noise_ratio = 1e9;
  const ImageFitResult alone = fit_to_image(im.mesh, im.ph.volume, p);
  const ImageFitResult fit = fit_to_image(both, im.ph.volume, p);
  ASSERT_TRUE(fit.report.run) << fit.report.skipped_because;
  EXPECT_EQ(fit.report.shells, 2u);
  EXPECT_EQ(alone.report.shells, 1u);
  TriangleMesh sphere = im.mesh;
  sphere.vertices.assign(fit.mesh.vertices.begin(), fit.mesh.vertices.begin() + offset);
  const Distances d_alone = to_truth(alone.mesh, im.ph), d_both = to_truth(sphere, im.ph);
  EXPECT_LT(std::abs(d_both.mean_signed), 0.015);
  EXPECT_NEAR(d_both.mean_signed, d_alone.mean_signed, 0.005);
  double shrink = 0;
  for (std::size_t i = static_cast<std::size_t>(offset); i < both.vertices.size(); ++i)
    shrink += (fit.mesh.vertices[i] - corner).norm() - (both.vertices[i] - corner).norm();
  shrink /= static_cast<double>(both.vertices.size() - static_cast<std::size_t>(offset));
  EXPECT_LT(shrink, -0.3) << "the ball's radius change (mm)";  // measured: sphere +0.0027 (alone +0.0028), ball -0.59 mm
}

TEST(ImageFit, SameBytesAtAnyThreadCount) {
  const Imaged im = image(phantom::Shape::sphere(4.0), 60.0, 3);
  ImageFitResult one, two;
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 1);
    one = fit_to_image(im.mesh, im.ph.volume, params_for(im));
  }
  {
    tbb::global_control c(tbb::global_control::max_allowed_parallelism, 2);
    two = fit_to_image(im.mesh, im.ph.volume, params_for(im));
  }
  ASSERT_TRUE(one.report.run);
  EXPECT_EQ(one.mesh.vertices, two.mesh.vertices);
}

// A sphere of radius 10 mm with air (−1000 HU) instead of tissue beyond a plane 4 mm from its
// centre, as a skull has air outside and brain inside. Regions across the plane see two
// tissue levels; regions wholly in air a contrast twice the tissue's. The model holds only
// where the tissue is one level: there the fit runs, everywhere else the vertices stay exactly
// where they were, and the report says where and why.
TEST(ImageFit, RunsOnlyWhereTheModelFits) {
  Imaged im = image(phantom::Shape::sphere(10.0), 30.0, 3);
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& v : im.mesh.vertices) centre += v;
  centre /= static_cast<double>(im.mesh.vertices.size());
  const double plane = centre.x() + 4.0;
  const Grid& g = im.ph.volume.grid;
  const double tissue = 40.0, bone = 1200.0, air = -1000.0;
  for (int k = 0; k < g.nz; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nx; ++i)
        if (g.grid_mm(i, j, k).x() > plane) {
          float& v = im.ph.volume.values[g.index(i, j, k)];
          const double f = (v - tissue) / (bone - tissue);  // bone fraction, noise included
          v = static_cast<float>(air + f * (bone - air));
        }
  const ImageFitParams p = params_for(im);
  const ImageFitResult fit = fit_to_image(im.mesh, im.ph.volume, p);
  ASSERT_TRUE(fit.report.run) << fit.report.skipped_because;
  std::size_t refused = 0;
  for (const ImageFitRegion& r : fit.report.regions) {
    if (r.fitted) {
      EXPECT_LE(r.centre_mm[0] + 0.5 * p.region_mm, plane) << "a fitted region reaches into the air";
      EXPECT_LT(r.tissue_spread, 0.10);
    } else if (r.refused_because.rfind("too few", 0) != 0) {
      ++refused;
      EXPECT_GT(r.centre_mm[0] + 0.5 * p.region_mm, plane) << r.refused_because;
    }
  }
  EXPECT_GT(fit.report.regions_fitted, 0u);
  EXPECT_GT(refused, 0u);
  EXPECT_LT(fit.report.vertices_free, im.mesh.vertices.size());
  std::size_t moved_in_air = 0, moved = 0;
  for (std::size_t i = 0; i < im.mesh.vertices.size(); ++i) {
    const bool m = fit.mesh.vertices[i] != im.mesh.vertices[i];
    moved += m;
    if (im.mesh.vertices[i].x() > plane) moved_in_air += m;
  }
  EXPECT_EQ(moved_in_air, 0u);
  EXPECT_GT(moved, fit.report.vertices_free / 2);
  EXPECT_NE(fit.report.why.find("not fitted"), std::string::npos) << fit.report.why;
  // Where it ran, the fit does what it does on the plain phantom: closer to the truth.
  EXPECT_LT(to_truth(fit.mesh, im.ph).mean_abs, to_truth(im.mesh, im.ph).mean_abs);
}

// A fit that would change the enclosed volume by more than max_volume_change is not applied:
// the mesh comes back as it was, and the report says what it would have done.
TEST(ImageFit, AVolumeChangeBeyondTheBoundIsNotApplied) {
  const Imaged im = image(phantom::Shape::sphere(5.0), 60.0, 2);
  const ImageFitResult free_fit = fit_to_image(im.mesh, im.ph.volume, params_for(im));
  ASSERT_TRUE(free_fit.report.run);
  const double before = check::signed_volume_mm3(im.mesh);
  const double change = free_fit.report.volume_change_mm3 / before;
  EXPECT_GT(change, 0.005) << "the premise: the fit moves the mid-value surface out";  // σ²/R over R: ~ +3 %
  EXPECT_FALSE(free_fit.report.refused);
  ImageFitParams p = params_for(im);
  p.max_volume_change = 0.5 * change;
  const ImageFitResult bounded = fit_to_image(im.mesh, im.ph.volume, p);
  EXPECT_TRUE(bounded.report.refused);
  EXPECT_EQ(bounded.mesh.vertices, im.mesh.vertices);
  EXPECT_NEAR(bounded.report.volume_change_mm3, free_fit.report.volume_change_mm3, 1e-9);
  EXPECT_EQ(bounded.report.why.rfind("not applied", 0), 0u) << bounded.report.why;
}

TEST(ImageFit, WhatItCannotJudgeIsLeftAlone) {
  const Imaged im = image(phantom::Shape::sphere(4.0), 0.0, 4);
  // No PSF given: off.
  const ImageFitResult off = fit_to_image(im.mesh, im.ph.volume, ImageFitParams{});
  EXPECT_FALSE(off.report.run);
  EXPECT_EQ(off.mesh.vertices, im.mesh.vertices);
  // An open mesh has no inside to image.
  TriangleMesh open = im.mesh;
  open.triangles.pop_back();
  const ImageFitResult holed = fit_to_image(open, im.ph.volume, params_for(im));
  EXPECT_FALSE(holed.report.run);
  EXPECT_NE(holed.report.skipped_because.find("closed"), std::string::npos);
  EXPECT_EQ(holed.mesh.vertices, open.vertices);
  // Inverted grey values (a dark object): no positive contrast to fit.
  Volume negative = im.ph.volume;
  for (float& v : negative.values) v = -v;
  const ImageFitResult dark = fit_to_image(im.mesh, negative, params_for(im));
  EXPECT_FALSE(dark.report.run);
  EXPECT_EQ(dark.mesh.vertices, im.mesh.vertices);
}

}  // namespace
}  // namespace ctmesh::imagefit

namespace ctmesh::imagefit {
namespace {

// A real scan: the Philips head phantom's 5 mm series (../shared/data), whose blur the pipeline
// measures at σ 0.68 mm in-plane, 1.59 mm along the slices (1.5 pixels: compensated by
// default). Air outside the skull, brain inside and a plastic bone of no one level: the model
// fits (almost) nowhere, and the fit must not move the surface there. Before the model check it
// took this series' surface 0.41 mm out on average and its volume +17 %.
TEST(ImageFitRealScan, PhilipsHeadPhantomIsLeftAlone) {
  CTMESH_REQUIRE_SHARED_DATA("philips_head_phantom/dicom_5mm");
  const Volume vol = io::read_volume(test::shared_data_dir() / "philips_head_phantom/dicom_5mm").volume;
  mc::McParams mp;
  mp.threshold = 400;
  const TriangleMesh mesh = mc::marching_cubes(vol, mp).mesh;
  ImageFitParams p;
  p.sigma_mm = 0.68;
  p.sigma_axial_mm = 1.59;
  p.foreign_above = 400;
  const ImageFitResult fit = fit_to_image(mesh, vol, p);
  ASSERT_GT(fit.report.regions.size(), 100u) << fit.report.skipped_because;
  EXPECT_LT(fit.report.regions_fitted, fit.report.regions.size() / 20) << fit.report.why << fit.report.skipped_because;
  std::size_t moved = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) moved += fit.mesh.vertices[i] != mesh.vertices[i];
  EXPECT_LT(moved, mesh.vertices.size() / 20);
  const double before = check::signed_volume_mm3(mesh), after = check::signed_volume_mm3(fit.mesh);
  EXPECT_LT(std::abs(after - before), 0.01 * before);
  const std::string said = fit.report.run ? fit.report.why : fit.report.skipped_because;
  EXPECT_NE(said.find("two tissue levels"), std::string::npos) << said;
}

}  // namespace
}  // namespace ctmesh::imagefit
