// Tests of src/pipeline (run_reconstruction) and of `ctmesh reconstruct`: a sphere phantom
// at 0.352 x 0.352 x 1.0 mm with 20 HU noise, checked against its analytic truth.

#include "pipeline/reconstruct.h"

#include "compare/compare.h"

#include "core/errors.h"
#include "phantom/phantom.h"
#include "io/read_volume.h"
#include "support/test_paths.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>

namespace ctmesh::pipeline {
namespace {

phantom::PhantomResult sphere_phantom() {
  phantom::PhantomParams pp;
  pp.shape = phantom::ShapeKind::sphere;
  pp.dims.radius_mm = 8.0;
  pp.spacing_mm = {0.352, 0.352, 1.0};
  pp.noise_hu = 20.0;
  return phantom::make_phantom(pp);
}

// Mean and largest |signed distance| of a mesh's vertices (LPS) to the phantom's truth.
struct VertexDistance {
  double mean = 0, max = 0;
};
VertexDistance vertex_distance(const TriangleMesh& mesh, const phantom::Shape& truth) {
  VertexDistance out;
  for (const auto& v : mesh.vertices) {
    const double d = std::abs(truth.signed_distance_mm(v));
    out.mean += d;
    out.max = std::max(out.max, d);
  }
  out.mean /= static_cast<double>(mesh.vertices.size());
  return out;
}

TEST(Reconstruct, SpherePhantomGivesAClosedAccurateMesh) {
  const phantom::PhantomResult ph = sphere_phantom();
  ReconstructParams p;
  p.segment.threshold = 620.0;  // midpoint of bone 1200 / tissue 40 HU
  p.segment.selection = segment::Selection::largest;
  const ReconstructResult r = run_reconstruction(ph.volume, p);
  ASSERT_TRUE(r.report.check_run);
  // 20 HU, no PSF: the default psf_mode measures the edges (the pixel's box, 0.29 pixel) and
  // compensates nothing.
  EXPECT_TRUE(r.report.psf_estimated);
  EXPECT_FALSE(r.report.psf_compensated);
  EXPECT_FALSE(r.report.psf_not_compensated_because.empty());
  EXPECT_FALSE(r.report.image_fit.run);
  EXPECT_TRUE(r.report.check.closed());
  EXPECT_TRUE(r.report.check.manifold());
  EXPECT_TRUE(r.report.check.oriented());
  EXPECT_TRUE(r.report.check.outward());
  EXPECT_GT(r.report.contours.gap_points, 0u);
  EXPECT_TRUE(r.report.bilateral_run);
  EXPECT_NEAR(r.report.sigma_c_mm, 3 * 0.352, 1e-12);
  EXPECT_EQ(r.report.t_a, 2.0);  // 1.0 mm slices
  // Vertices are in the LPS frame: compare with the posed analytic truth.
  const VertexDistance vd = vertex_distance(r.mesh, ph.truth);
  const double mean = vd.mean, mx = vd.max;
  const double exact = ph.truth.exact_volume_mm3();
  std::printf("sphere R=8: %zu vertices, mean |d| %.4f mm, max %.4f mm, volume %.1f vs %.1f mm3 (%+.3f %%)\n",
              r.mesh.vertices.size(), mean, mx, r.report.check.volume_mm3, exact,
              100.0 * (r.report.check.volume_mm3 - exact) / exact);
  EXPECT_LT(mean, 0.03);
  EXPECT_LT(mx, 0.2);
  EXPECT_NEAR(r.report.check.volume_mm3, exact, 0.005 * exact);
}

// A thin rod lying across the slices (capsule r 2 mm, seed 2 tilts its axis to 13° from the
// slice plane), 1 mm slices, 20 HU: between two slices its walls bulge out of the chord of the
// two contours by up to r − √(r² − 0.25) = 0.064 mm. At this noise (relative noise 0.019) every
// column that changes sign gets a gap sample, walls included (ContourParams::
// dense_gap_max_relative_noise); forced sparse (0), the walls between the slices are left to
// the fits of the contour points. *Measured* (seeds 2–6): sparse mean |d| 0.016–0.022 mm, max
// 0.050–0.070 mm; dense 0.012–0.015 / 0.040–0.049 mm.
TEST(Reconstruct, ThinRodAcrossTheSlicesKeepsItsBulgeBetweenThem) {
  phantom::PhantomParams pp;
  pp.shape = phantom::ShapeKind::capsule;
  pp.dims.radius_mm = 2.0;
  pp.dims.half_length_mm = 4.0;
  pp.rotate_deg = 90.0;
  pp.seed = 2;
  pp.spacing_mm = {0.352, 0.352, 1.0};
  pp.noise_hu = 20.0;
  const phantom::PhantomResult ph = phantom::make_phantom(pp);
  ReconstructParams p;
  p.segment.threshold = 620.0;
  p.segment.selection = segment::Selection::largest;
  p.contours.dense_thin_columns = false;  // the rod's top and bottom rows: one slice of bone
  double mean[2], mx[2];
  std::size_t gaps[2];
  for (int dense = 0; dense < 2; ++dense) {
    p.contours.dense_gap_max_relative_noise = dense ? ReconstructParams{}.contours.dense_gap_max_relative_noise : 0.0;
    const ReconstructResult r = run_reconstruction(ph.volume, p);
    ASSERT_TRUE(r.report.check_run);
    EXPECT_TRUE(r.report.check.closed() && r.report.check.manifold() && r.report.check.outward());
    EXPECT_EQ(r.report.contours.dense_gap_samples, dense == 1);
    const VertexDistance vd = vertex_distance(r.mesh, ph.truth);
    mean[dense] = vd.mean;
    mx[dense] = vd.max;
    gaps[dense] = r.report.contours.gap_points;
    std::printf("rod r 2 mm, %s gap samples (%zu, relative noise %.4f): mean |d| %.4f mm, max %.4f mm\n",
                dense ? "dense" : "sparse", gaps[dense], r.report.contours.relative_noise, mean[dense], mx[dense]);
  }
  EXPECT_GT(gaps[1], gaps[0]);
  EXPECT_LT(mx[1], 0.05);
  EXPECT_LT(mean[1], 0.85 * mean[0]);
}

// A thin disc imaged like real CT (cylinder r 4 mm, 1.4 mm thick, σ 0.5 mm, 60 HU, 1 mm
// slices): its columns have bone in one slice or two, where every gap sample is kept whatever
// the noise (ContourParams::dense_thin_columns); off, they are thinned like those of a thick
// bone's top.
TEST(BlurredPhantom, ThinDiscKeepsEveryGapSampleOfItsThinColumns) {
  phantom::PhantomParams pp = phantom::realistic_imaging();
  pp.shape = phantom::ShapeKind::cylinder;
  pp.dims.radius_mm = 4.0;
  pp.dims.half_length_mm = 0.7;
  pp.seed = 1;
  const phantom::PhantomResult ph = phantom::make_phantom(pp);
  ReconstructParams p;
  p.segment.threshold = 620.0;
  p.segment.selection = segment::Selection::largest;
  p.psf_mode = ReconstructParams::PsfMode::always;
  p.image_fit = false;  // the contour stage's samples, not the fit to the grey values (stage H0)
  double mean[2], mx[2];
  std::size_t thin[2], gaps[2];
  for (int on = 0; on < 2; ++on) {
    p.contours.dense_thin_columns = on == 1;
    const ReconstructResult r = run_reconstruction(ph.volume, p);
    ASSERT_TRUE(r.report.check_run);
    EXPECT_TRUE(r.report.check.closed() && r.report.check.manifold() && r.report.check.outward());
    EXPECT_FALSE(r.report.contours.dense_gap_samples);  // 60 HU: relative noise 0.05
    const VertexDistance vd = vertex_distance(r.mesh, ph.truth);
    mean[on] = vd.mean;
    mx[on] = vd.max;
    thin[on] = r.report.contours.gap_points_thin;
    gaps[on] = r.report.contours.gap_points;
    std::printf("disc 1.4 mm, thin columns %s: %zu gap samples (%zu thin), mean |d| %.4f mm, max %.4f mm, volume %+.2f %%\n",
                on ? "dense" : "thinned", gaps[on], thin[on], mean[on], mx[on],
                100 * (r.report.check.volume_mm3 - ph.truth.exact_volume_mm3()) / ph.truth.exact_volume_mm3());
  }
  EXPECT_EQ(thin[0], 0u);
  EXPECT_GT(thin[1], 0u);
  EXPECT_GT(gaps[1], gaps[0]);
  EXPECT_LT(mean[1], mean[0]);
}

// A sphere imaged through the realistic-imaging PSF (Gaussian, σ 0.5 mm; 60 HU noise, 1 mm
// slices): the mid-value threshold finds the blurred edge about σ²/R inside the true surface
// (−3σ²/R of the volume, −0.94 % at R 8 mm). Stage F2 with the PSF's σ moves the points back
// out: the volume must then be within 0.3 % of the truth, while without it the shrinkage must
// be there (else this test would not test the stage).
TEST(BlurredPhantom, PsfCompensationRecoversTheVolume) {
  phantom::PhantomParams pp = phantom::realistic_imaging();
  pp.shape = phantom::ShapeKind::sphere;
  pp.dims.radius_mm = 8.0;
  const phantom::PhantomResult ph = phantom::make_phantom(pp);
  const double exact = ph.truth.exact_volume_mm3();
  ReconstructParams p;
  p.segment.threshold = 620.0;
  p.segment.selection = segment::Selection::largest;
  // 0: no compensation (neither the PSF nor the slice profile), 1: the phantom's σ given (with
  // the slice profile, the default), 2: σ measured from the grey values (the default psf_mode,
  // which compensates it here: σ 0.51 mm is 1.4 pixels).
  double volume_error[3], mean_signed[3];
  for (int mode = 0; mode < 3; ++mode) {
    p.slice_profile = mode > 0;
    p.blur.psf_sigma_mm = mode == 1 ? pp.psf_sigma_mm : 0.0;
    p.psf_mode = mode == 2 ? ReconstructParams::PsfMode::when_blurred : ReconstructParams::PsfMode::off;
    const ReconstructResult r = run_reconstruction(ph.volume, p);
    EXPECT_EQ(r.report.blur.run, mode > 0);
    EXPECT_EQ(r.report.psf_estimated, mode == 2);
    EXPECT_EQ(r.report.psf_compensated, mode == 2) << r.report.psf_not_compensated_because;
    double sum = 0;
    for (const auto& v : r.mesh.vertices) sum += ph.truth.signed_distance_mm(v);
    mean_signed[mode] = sum / static_cast<double>(r.mesh.vertices.size());
    volume_error[mode] = (r.report.check.volume_mm3 - exact) / exact;
    std::printf("PSF sigma %.2f mm, compensation %d (sigma %.3f / axial %.3f mm): volume %+.3f %%, mean signed distance %+.4f mm, blur shift %+.4f mm\n",
                pp.psf_sigma_mm, mode, r.report.blur.psf_sigma_mm, r.report.blur.psf_sigma_axial_mm, 100 * volume_error[mode],
                mean_signed[mode], r.report.blur.mean_shift_mm);
    if (mode == 2) {
      // The edge's σ is the PSF's with the pixel's box (0.352 mm wide) added; along the slice
      // axis the slice's box (1 mm) instead.
      ASSERT_TRUE(r.report.psf_estimated && r.report.psf_estimate.ok);
      const double in_plane = std::sqrt(0.25 + 0.352 * 0.352 / 12), axial = std::sqrt(0.25 + 1.0 / 12);
      EXPECT_NEAR(r.report.psf_estimate.sigma_mm, in_plane, 0.05 * in_plane);
      EXPECT_NEAR(r.report.psf_estimate.sigma_axial_mm, axial, 0.05 * axial);
    }
  }
  // *Measured*: -0.98 % / -0.018 mm off, +0.23 % / +0.015 mm on (vertex distances sit above the
  // faces' chords, so their mean is not the area mean the volume reflects); measured σ: the
  // volume over-shoots more (the pipeline already recovers part of the blur's shift).
  EXPECT_LT(volume_error[0], -0.006);  // the blur's shrinkage
  EXPECT_LT(mean_signed[0], -0.010);
  EXPECT_NEAR(volume_error[1], 0.0, 0.003);
  EXPECT_LT(std::abs(mean_signed[1]), std::abs(mean_signed[0]));
  EXPECT_NEAR(volume_error[2], 0.0, 0.01);  // the realistic-imaging target
  EXPECT_LT(std::abs(volume_error[2]), std::abs(volume_error[0]));
}

// The same PSF imaged at TotalSegmentator's pixel (0.977 mm): the edge's σ, the PSF with the
// pixel's box, is 0.57 mm = 0.58 pixel, below the default psf_min_blur_px, so the default
// psf_mode measures it and compensates nothing (where a threshold's shift is a fraction of a
// pixel; *measured* on TotalSegmentator, compensating costs two handles), while `always` does.
TEST(BlurredPhantom, BlurBelowAPixelIsMeasuredButNotCompensatedByDefault) {
  phantom::PhantomParams pp = phantom::realistic_imaging();
  pp.shape = phantom::ShapeKind::sphere;
  pp.dims.radius_mm = 8.0;
  pp.spacing_mm = {0.977, 0.977, 2.0};
  const phantom::PhantomResult ph = phantom::make_phantom(pp);
  ReconstructParams p;
  p.segment.threshold = 620.0;
  p.segment.selection = segment::Selection::largest;
  const ReconstructResult by_default = run_reconstruction(ph.volume, p);
  ASSERT_TRUE(by_default.report.psf_estimated);
  ASSERT_TRUE(by_default.report.psf_estimate.ok);
  const double in_plane = std::sqrt(0.25 + 0.977 * 0.977 / 12);
  EXPECT_NEAR(by_default.report.psf_estimate.sigma_mm, in_plane, 0.1 * in_plane);
  EXPECT_FALSE(by_default.report.psf_compensated);
  EXPECT_NE(by_default.report.psf_not_compensated_because.find("below 1.00"), std::string::npos)
      << by_default.report.psf_not_compensated_because;
  EXPECT_FALSE(by_default.report.image_fit.run);
  p.psf_mode = ReconstructParams::PsfMode::always;
  const ReconstructResult always = run_reconstruction(ph.volume, p);
  EXPECT_TRUE(always.report.psf_compensated);
  EXPECT_TRUE(always.report.image_fit.run) << always.report.image_fit.skipped_because;
  EXPECT_GT(always.report.check.volume_mm3, by_default.report.check.volume_mm3);  // the blur's shrinkage undone
}

// The realistic-imaging vertebra (PSF σ 0.5 mm, 60 HU, 1 mm slices, seed 1) with the PSF
// measured from the grey values: with stage H0 (the fit to the grey values through the imaging
// model) it must meet issue #3's realistic targets; without it, it must miss them where the
// blur shrinks thin bone (else this test would not test the stage). *Measured*: mean / RMS /
// max 0.018 / 0.025 / 0.194 mm, 4.01°, volume +0.06 %, area +0.11 %; without H0 0.032 / 0.044 /
// 0.368 mm, 4.88° (the phantom's PSF in the continuous domain; seeds 2, 4 and 6 miss the max
// by 0.01–0.04 mm at the processes' tips, see README).
TEST(BlurredPhantom, ImageFitMeetsTheRealisticTargetsOnTheVertebra) {
  phantom::PhantomParams pp = phantom::realistic_imaging();
  pp.shape = phantom::ShapeKind::vertebra;
  pp.seed = 1;
  const phantom::PhantomResult ph = phantom::make_phantom(pp);
  ReconstructParams p;
  p.segment.threshold = 620.0;  // the default psf_mode measures σ 0.51 mm = 1.4 pixels and compensates it
  compare::TruthStats stats[2];
  double volume[2], area[2];
  for (int fit = 0; fit < 2; ++fit) {
    p.image_fit = fit == 1;
    const ReconstructResult r = run_reconstruction(ph.volume, p);
    ASSERT_TRUE(r.report.check_run);
    EXPECT_EQ(r.report.image_fit.run, fit == 1) << r.report.image_fit.skipped_because;
    EXPECT_TRUE(r.report.check.closed() && r.report.check.manifold() && r.report.check.outward());
    EXPECT_EQ(r.report.genus, ph.truth.genus());
    stats[fit] = compare::distance_to_truth(r.mesh, ph.truth);
    EXPECT_GE(r.report.check.quality.radius_ratio_min, 0.30);
    EXPECT_GE(r.report.check.quality.radius_ratio_mean, 0.90);
    volume[fit] = r.report.check.volume_mm3;
    area[fit] = r.report.check.area_mm2;
    std::printf("image fit %s: mean %.4f RMS %.4f max %.4f mm, normals %.2f deg, volume %+.2f %%, area %+.2f %%, %.2f s\n",
                fit ? "on" : "off", stats[fit].mean_mm, stats[fit].rms_mm, stats[fit].max_mm, stats[fit].normal_rms_deg,
                100 * (volume[fit] / ph.truth.exact_volume_mm3() - 1), 100 * (area[fit] / ph.truth.exact_area_mm2() - 1),
                r.report.seconds_image_fit);
  }
  EXPECT_GT(stats[0].max_mm, 0.30);
  EXPECT_GT(stats[0].normal_rms_deg, 4.5);
  EXPECT_LT(stats[1].mean_mm, 0.040);
  EXPECT_LT(stats[1].rms_mm, 0.050);
  EXPECT_LT(stats[1].max_mm, 0.20);
  EXPECT_LT(stats[1].normal_rms_deg, 4.5);
  EXPECT_LT(std::abs(volume[1] / ph.truth.exact_volume_mm3() - 1), 0.01);
  EXPECT_LT(std::abs(area[1] / ph.truth.exact_area_mm2() - 1), 0.02);
}

TEST(Reconstruct, ParamsValidation) {
  ReconstructParams p;
  EXPECT_NO_THROW(p.validate());
  p.sigma_c_px = 0;
  EXPECT_THROW(p.validate(), InvalidParameter);
  p = {};
  p.bilateral.passes = -1;
  EXPECT_THROW(p.validate(), InvalidParameter);
}

TEST(ReconstructCli, ExitCodes) {
  const auto dir = test::scratch_dir();
  const std::string exe = test::ctmesh_exe().string();
  std::string out;
  EXPECT_EQ(test::run_command(exe + " reconstruct " + (dir / "missing.nrrd").string() + " -o " + (dir / "m.stl").string(), &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " reconstruct in.nrrd -o " + (dir / "m.xyz").string(), &out), 2) << out;
  EXPECT_EQ(test::run_command(exe + " reconstruct in.nrrd -o " + (dir / "no_such_dir" / "m.stl").string(), &out), 3) << out;
  // A real run: phantom -> reconstruct -> STL + report.
  ASSERT_EQ(test::run_command(exe + " phantom --shape sphere --radius-mm 6 --quiet -o " + (dir / "s.nrrd").string(), &out), 0) << out;
  const int rc = test::run_command(exe + " reconstruct " + (dir / "s.nrrd").string() + " -o " + (dir / "s.stl").string() +
                                       " --threshold 620 --selection largest --quiet --report " + (dir / "r.json").string(),
                                   &out);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_TRUE(std::filesystem::exists(dir / "s.stl"));
  EXPECT_TRUE(std::filesystem::exists(dir / "r.json"));
  // Nothing above the threshold: a one-line error naming the file and the volume's range, exit 2, no output.
  const std::string in = (dir / "s.nrrd").string();
  EXPECT_EQ(test::run_command(exe + " reconstruct " + in + " --threshold 5000 --quiet -o " + (dir / "e.stl").string(), &out), 2);
  EXPECT_NE(out.find("s.nrrd: no bone selected: the threshold 5000 HU is at or above the volume's maximum"), std::string::npos)
      << out;
  EXPECT_FALSE(std::filesystem::exists(dir / "e.stl"));
  for (const char* bad : {"-0.5", "fast", "0.5mm"}) {
    EXPECT_EQ(test::run_command(exe + " reconstruct " + in + " --psf-sigma-mm " + bad + " -o " + (dir / "b.stl").string(), &out), 2) << bad;
    EXPECT_NE(out.find("must be 'when-blurred', 'auto' or a number >= 0"), std::string::npos) << out;
  }
  // --psf-sigma-mm auto on this phantom (no PSF: the edge is the pixel's box) measures a blur
  // below the estimate's bound and leaves the points alone; the report says so.
  ASSERT_EQ(test::run_command(exe + " reconstruct " + in + " --threshold 620 --selection largest --psf-sigma-mm auto -o " +
                                  (dir / "a.stl").string() + " --report " + (dir / "a.json").string(),
                              &out),
            0)
      << out;
  EXPECT_NE(out.find("psf         not resolved"), std::string::npos) << out;
  EXPECT_TRUE(std::filesystem::exists(dir / "a.stl"));
}


// The real volumes of ../shared/data are reconstructed once each, in
// tests/tetmesh/reconstructions_test.cpp (TetgenOnRealVolumes.*): the pipeline's gate, its repair
// stage and TetGen are checked there on the same reconstruction.

}  // namespace
}  // namespace ctmesh::pipeline
