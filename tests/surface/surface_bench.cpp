// ctmesh_surface_bench: measured figures of reconstruct_surface() against the analytic truth
// for phantom shapes (sphere, torus, vertebra) at 0.352×0.352×{1.0, 0.5} mm, noise 20 HU,
// random rotation. Not a unit test (a few seconds per case); prints one line per case.
// Usage: ctmesh_surface_bench [--k N] [--dz MM] [--no-sag] [--t-err X] [--seed N] [shape ...]
//        (default: sphere torus vertebra at dz 1.0 and 0.5)
#include "e2e.h"
#include "io/read_volume.h"
#include "support/test_paths.h"
#include "check/self_intersections.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>
#include "support/bench_main.h"

using namespace ctmesh;
using namespace ctmesh::surface;
using namespace ctmesh::surface::test;

static int run_bench(int argc, char** argv) {
  std::vector<std::string> shapes;
  SurfaceParams sp;
  std::vector<double> dzs = {1.0, 0.5};
  std::uint64_t seed = 3;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--k" && i + 1 < argc) sp.optimize.projection_neighbours = std::stoi(argv[++i]);
    else if (a == "--dz" && i + 1 < argc) dzs = {std::stod(argv[++i])};
    else if (a == "--no-sag") sp.optimize.chord_sag_offset = false;
    else if (a == "--t-err" && i + 1 < argc) sp.cover.t_err = std::stod(argv[++i]);
    else if (a == "--seed" && i + 1 < argc) seed = std::stoull(argv[++i]);
    else shapes.push_back(a);
  }
  if (shapes.size() == 1 && shapes[0] == "headsq") {
    // Real data smoke run: VTK headsq (3.2 x 3.2 x 1.5 mm, bone threshold 1150), ../shared/data.
    const auto path = ctmesh::test::shared_data_dir() / "vtk_headsq" / "headsq.nrrd";
    if (!std::filesystem::exists(path)) {
      std::printf("skipped: %s not present\n", path.string().c_str());
      return 0;
    }
    const Volume vol = io::read_volume(path).volume;
    const double iso = 1150;
    Stopwatch sw;
    Mask mask;
    mask.grid = vol.grid;
    mask.labels.resize(vol.values.size());
    for (std::size_t i = 0; i < vol.values.size(); ++i) mask.labels[i] = vol.values[i] > iso ? 1 : 0;
    pointcloud::ContourParams cp;
    cp.iso_value = iso;
    const auto contours = pointcloud::extract_points(vol, mask, nullptr, cp);
    const pointcloud::OrientationField field{&vol.grid, &vol.values, false};
    const auto normals = pointcloud::estimate_normals(contours.cloud, &field);
    const PointCloud filtered = pointcloud::bilateral_filter(normals.cloud, &field).cloud;
    const double t_points = sw.seconds();
    mc::McParams mp;
    mp.threshold = iso;
    const TriangleMesh carrier = mc::marching_cubes(vol, mp).mesh;
    sw.restart();
    const SurfaceResult res = reconstruct_surface(filtered, carrier, sp);
    const double t_surface = sw.seconds();
    const auto tc = truth_quality(carrier, vol.grid, phantom::Shape::sphere(1.0), 0, 0);
    const auto tr = truth_quality(res.mesh, vol.grid, phantom::Shape::sphere(1.0), 0, 0);
    std::printf("headsq: points %zu (%.2f s), MC %zu tris euler %ld closed %d -> surface %zu tris euler %ld closed %d, "
                "self-intersecting pairs %zu, rr mean %.3f min %.3f, %.2f s\n%s\n",
                filtered.size(), t_points, carrier.triangles.size(), tc.euler, tc.closed_oriented,
                res.mesh.triangles.size(), tr.euler, tr.closed_oriented,
                check::find_self_intersections(res.mesh).intersecting_pairs.count, tr.rr_mean, tr.rr_min, t_surface,
                nlohmann::json(to_json(res.report)).dump().c_str());
    return 0;
  }
  if (shapes.empty()) shapes = {"sphere", "torus", "vertebra"};
  std::printf("| shape | dz mm | closed | genus (truth) | mean mm | RMS mm | max mm | normal RMS deg per face / area-weighted | dV %% | dA %% | rr mean | rr min | rr>0.8 | tris | MC tris | ratio | points s | MC s | surface s |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& name : shapes) {
    for (double dz : dzs) {
      phantom::PhantomParams pp;
      pp.shape = phantom::shape_kind_from_string(name);
      if (pp.shape == phantom::ShapeKind::sphere) pp.dims.radius_mm = 6.0;
      pp.spacing_mm = {0.352, 0.352, dz};
      pp.noise_hu = 20.0;
      pp.seed = seed;
      const E2eRun r = run_e2e(pp, sp);
      double ref_a = r.ph.truth.has_closed_form_measures() ? r.ph.truth.exact_area_mm2() : 0.0;
      double ref_v = r.ph.truth.has_closed_form_measures() ? r.ph.truth.exact_volume_mm3() : r.ph.report.exact_volume_mm3;
      if (!r.ph.truth.has_closed_form_measures()) {
        const phantom::SurfaceMeasure sm = phantom::measure_surface(r.ph.truth, 0.1);
        ref_a = sm.area_extrapolated_mm2;
        ref_v = sm.volume_extrapolated_mm3;
      }
      const TruthQuality q = truth_quality(r.result.mesh, r.ph.volume.grid, r.ph.truth, ref_v, ref_a);
      std::printf("| %s | %.1f | %s | %d (%d) | %.4f | %.4f | %.3f | %.2f / %.2f | %+.3f | %+.3f | %.3f | %.3f | %.3f | %zu | %zu | %.2f | %.2f | %.2f | %.2f |\n",
                  name.c_str(), dz, q.closed_oriented ? "yes" : "NO", q.genus, r.ph.truth.genus(), q.dist_mean,
                  q.dist_rms, q.dist_max, q.normal_rms_deg, q.normal_rms_area_deg, 100 * q.volume_err, 100 * q.area_err, q.rr_mean,
                  q.rr_min, q.rr_above_08, q.triangles, r.carrier.triangles.size(),
                  static_cast<double>(q.triangles) / static_cast<double>(r.carrier.triangles.size()), r.seconds_points,
                  r.seconds_mc, r.seconds_surface);
      double ar = 0, af = 0, sf = 0, maxf = 0;
      for (const auto& x : r.raw.points) ar += std::abs(r.ph.truth.signed_distance_mm(r.ph.volume.grid.to_lps(x)));
      for (const auto& x : r.filtered.points) {
        const double d = r.ph.truth.signed_distance_mm(r.ph.volume.grid.to_lps(x));
        af += std::abs(d);
        sf += d;
        maxf = std::max(maxf, std::abs(d));
      }
      std::printf("|   input points | %zu | raw mean |d| %.4f | filtered mean |d| %.4f, signed %+.4f, max %.3f | self-intersecting pairs %zu | surface %.2f s (cover %.2f, dual %.2f, optimise %.2f) |\n",
                  r.filtered.size(), ar / r.raw.size(), af / r.filtered.size(), sf / r.filtered.size(), maxf,
                  check::find_self_intersections(r.result.mesh).intersecting_pairs.count,
                  r.result.report.seconds, r.result.report.cover.seconds, r.result.report.connectivity.seconds,
                  r.result.report.optimize.seconds);
      std::fflush(stdout);
    }
  }
  return 0;
}

int main(int argc, char** argv) {
  return ctmesh::test::bench_main(argc, argv, "Usage: ctmesh_surface_bench [--k N] [--dz MM] [--no-sag] [--t-err X] [--seed N] [shape ...]\n  reconstruct_surface() against the analytic truth (default: sphere torus vertebra at dz 1.0 and 0.5)", [&] { return run_bench(argc, argv); });
}
