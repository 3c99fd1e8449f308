// ctmesh_pointcloud_bench: accuracy of stages C-F (contours + gap/cap samples, normals,
// bilateral filter) on the analytic phantoms of src/phantom. Not a unit test (it takes
// seconds per case): run it by hand and copy the table into reports.
//
//   ctmesh_pointcloud_bench [--quick]
//
// For each case: phantom -> threshold segmentation at the bone/tissue midpoint (largest
// component) -> extract_points (grey) -> estimate_normals (oriented by the mask's signed
// distance) -> bilateral_filter (compensated default, and literal). Reported: point-to-truth
// distance (mean |d|, mean signed d, RMS, max), normal angle to the truth (RMS), by source,
// and the volume proxy ΔV/V ≈ Δ(mean d) · A / V (A, V of the truth).

#include "phantom/phantom.h"
#include "pointcloud/bilateral.h"
#include "pointcloud/contours.h"
#include "pointcloud/normals.h"
#include "segment/distance.h"
#include "segment/segment.h"

#include "core/timer.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>
#include "support/bench_main.h"

using namespace ctmesh;

namespace {

struct Stats {
  double mean_abs = 0, mean_signed = 0, rms = 0, max_abs = 0, normal_rms_deg = 0;
  std::size_t n = 0;
};

Stats measure(const PointCloud& c, const Grid& g, const phantom::Shape& truth, int only_source = -1) {
  Stats s;
  double ang2 = 0;
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (only_source >= 0 && static_cast<int>(c.source[i]) != only_source) continue;
    const Eigen::Vector3d p = g.to_lps(c.points[i]);
    const double d = truth.signed_distance_mm(p);
    s.mean_abs += std::abs(d);
    s.mean_signed += d;
    s.rms += d * d;
    s.max_abs = std::max(s.max_abs, std::abs(d));
    if (c.has_normals()) {
      const Eigen::Vector3d n = g.axes * c.normals[i];
      const double cosang = std::clamp(n.normalized().dot(truth.normal(p)), -1.0, 1.0);
      ang2 += std::pow(std::acos(cosang) * 180.0 / 3.14159265358979323846, 2);
    }
    ++s.n;
  }
  if (s.n) {
    s.mean_abs /= s.n;
    s.mean_signed /= s.n;
    s.rms = std::sqrt(s.rms / s.n);
    s.normal_rms_deg = std::sqrt(ang2 / s.n);
  }
  return s;
}

// Gap-sample error binned by the truth normal's |n_z| (1 = surface parallel to the slices).
void gap_bins(const PointCloud& c, const Grid& g, const phantom::Shape& truth) {
  double sum[5] = {0, 0, 0, 0, 0}, mx[5] = {0, 0, 0, 0, 0};
  std::size_t n[5] = {0, 0, 0, 0, 0};
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (c.source[i] != PointSource::gap) continue;
    const Eigen::Vector3d p = g.to_lps(c.points[i]);
    const double nz = std::abs((g.axes.transpose() * truth.normal(p)).z());
    const int b = std::min(4, static_cast<int>(nz * 5));
    const double d = std::abs(truth.signed_distance_mm(p));
    sum[b] += d;
    mx[b] = std::max(mx[b], d);
    ++n[b];
  }
  std::printf("  gap |d| by |n_z|:");
  for (int b = 0; b < 5; ++b) std::printf("  [%.1f,%.1f) n=%zu mean %.3f max %.3f", b / 5.0, (b + 1) / 5.0, n[b], n[b] ? sum[b] / n[b] : 0.0, mx[b]);
  std::printf("\n");
}

void print(const char* what, const Stats& s) {
  std::printf("  %-28s n=%7zu  mean|d| %.4f  mean d %+.4f  rms %.4f  max %.4f mm  normal rms %5.2f deg\n", what, s.n,
              s.mean_abs, s.mean_signed, s.rms, s.max_abs, s.normal_rms_deg);
}

struct Case {
  const char* name;
  phantom::ShapeKind shape;
  double dz_mm, noise_hu, psf_mm;
};

}  // namespace

static int run_bench(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  std::vector<Case> cases = {
      {"sphere R10, 1.0 mm, 20 HU", phantom::ShapeKind::sphere, 1.0, 20.0, 0.0},
      {"sphere R10, 1.0 mm, PSF 0.5, 60 HU", phantom::ShapeKind::sphere, 1.0, 60.0, 0.5},
      {"torus 12/4, 1.0 mm, 20 HU", phantom::ShapeKind::torus, 1.0, 20.0, 0.0},
      {"vertebra, 1.0 mm, 20 HU", phantom::ShapeKind::vertebra, 1.0, 20.0, 0.0},
      {"vertebra, 1.0 mm, PSF 0.5, 60 HU", phantom::ShapeKind::vertebra, 1.0, 60.0, 0.5},
      {"vertebra, 0.5 mm, 20 HU", phantom::ShapeKind::vertebra, 0.5, 20.0, 0.0},
  };
  if (quick) cases.resize(2);
  if (argc > 1 && std::strcmp(argv[1], "--case") == 0 && argc > 2) cases = {cases[static_cast<std::size_t>(std::atoi(argv[2]))]};
  for (const Case& c : cases) {
    Stopwatch clock;
    phantom::PhantomParams pp;
    pp.shape = c.shape;
    pp.spacing_mm = {0.352, 0.352, c.dz_mm};
    pp.noise_hu = c.noise_hu;
    pp.psf_sigma_mm = c.psf_mm;
    const phantom::PhantomResult ph = phantom::make_phantom(pp);
    const double iso = 0.5 * (pp.bone_hu + pp.tissue_hu);
    segment::SegmentParams sp;
    sp.threshold = iso;
    sp.selection = segment::Selection::largest;
    const segment::SegmentResult seg = segment::segment(ph.volume, sp);
    const double t_phantom_seg = clock.seconds();
    std::printf("%s  (grid %d x %d x %d, phantom+segment %.1f s)\n", c.name, ph.volume.grid.nx, ph.volume.grid.ny,
                ph.volume.grid.nz, t_phantom_seg);

    pointcloud::ContourParams cp;
    cp.iso_value = iso;
    const pointcloud::ContourResult pts = pointcloud::extract_points(ph.volume, seg.mask, nullptr, cp);
    const Grid& g = ph.volume.grid;
    print("contour points (C)", measure(pts.cloud, g, ph.truth, 0));
    print("gap samples (C)", measure(pts.cloud, g, ph.truth, 1));
    print("cap samples (C)", measure(pts.cloud, g, ph.truth, 2));
    gap_bins(pts.cloud, g, ph.truth);
    {
      pointcloud::ContourParams lin = cp;
      lin.gap_height = pointcloud::ContourParams::GapHeight::field_linear;
      const PointCloud lc = pointcloud::extract_points(ph.volume, seg.mask, nullptr, lin).cloud;
      print("gap samples, field_linear", measure(lc, g, ph.truth, 1));
      gap_bins(lc, g, ph.truth);
      lin.gap_height = pointcloud::ContourParams::GapHeight::partial_volume;
      const PointCloud pc = pointcloud::extract_points(ph.volume, seg.mask, nullptr, lin).cloud;
      print("gap samples, partial_volume", measure(pc, g, ph.truth, 1));
      gap_bins(pc, g, ph.truth);
    }

    const std::vector<float> sd = segment::signed_distance_mm(seg.mask);
    const pointcloud::OrientationField field{&g, &sd, true};
    const pointcloud::NormalResult nr = pointcloud::estimate_normals(pts.cloud, &field);
    const Stats before = measure(nr.cloud, g, ph.truth);
    print("after normals (E)", before);
    std::printf("  %-28s outliers %zu + %zu, unreliable %zu, propagated %zu, unoriented %zu, %.2f s\n", "", nr.report.outliers_distance,
                nr.report.outliers_variation, nr.report.unreliable, nr.report.oriented_by_propagation, nr.report.unoriented,
                nr.report.seconds);

    double area = 0, volume = 0;
    if (ph.truth.has_closed_form_measures()) {
      area = ph.truth.exact_area_mm2();
      volume = ph.truth.exact_volume_mm3();
    } else {
      const phantom::SurfaceMeasure m = phantom::measure_surface(ph.truth, 0.25);
      area = m.area_extrapolated_mm2;
      volume = m.volume_extrapolated_mm3;
    }
    for (auto mode : {pointcloud::BilateralParams::Mode::compensated, pointcloud::BilateralParams::Mode::literal}) {
      pointcloud::BilateralParams bp;
      bp.mode = mode;
      bp.sigma_c_mm = 3.0 * g.spacing_x_mm;
      bp.sigma_s_mm = 2.0 * g.spacing_x_mm;
      const pointcloud::BilateralResult br = pointcloud::bilateral_filter(nr.cloud, &field, bp);
      const Stats after = measure(br.cloud, g, ph.truth);
      const bool lit = mode == pointcloud::BilateralParams::Mode::literal;
      print(lit ? "bilateral literal (F)" : "bilateral compensated (F)", after);
      std::printf("  %-28s volume proxy %+.3f %%, displacement mean %.4f max %.4f mm, clamped %zu, %.2f s\n", "",
                  100.0 * (after.mean_signed - before.mean_signed) * area / volume, br.report.mean_displacement_mm,
                  br.report.max_displacement_mm, br.report.steps_clamped, br.report.seconds);
    }
    std::printf("  total %.1f s\n\n", clock.seconds());
  }
  return 0;
}

int main(int argc, char** argv) {
  return ctmesh::test::bench_main(argc, argv, "Usage: ctmesh_pointcloud_bench [--quick] [--case N]\n  accuracy of contours, normals and the bilateral filter on the analytic phantoms", [&] { return run_bench(argc, argv); });
}
