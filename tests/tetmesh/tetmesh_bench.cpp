// ctmesh_tetmesh_bench: the speed target of `ctmesh tetra` (issue 6): about 1 million
// tetrahedra from a ~200,000-triangle reconstruction in <= 60 s on 2 cores, INP writing
// included. Not a ctest (too heavy for CI).
//
//   ctmesh_tetmesh_bench [--surface FILE] [--scale S] [--t-err T] [--target-tets N]
//                        [--max-volume-mm3 V] [--order 1|2] [--out FILE.inp]
//
// Without --surface it makes the vertebra phantom at `--scale` (default 2.6) with
// 0.352 x 0.352 x 0.5 mm voxels and 20 HU noise, reconstructs it with the pipeline (cover
// error T_err default 3e-6 instead of 1e-5: the adaptive cover's triangle count grows with
// detail, not with size: 109 k triangles at scale 2.6 and 114 k at 3.5 with 1e-5) and
// caches the surface (OFF, exact) under the build tree, so that re-runs time only the
// volume meshing. The volume bound defaults to surface volume / target * 2.1 (TetGen's
// tets average about 0.48 of the bound with -q1.414, measured). Timed steps, as in
// `ctmesh tetra`: fem gate (check_mesh), TetGen (child process + transfer), boundary and
// cavity handling, tet quality, second order (with --order 2), INP write. Prints the
// process's CPU time and the peak resident memory of this process and of the TetGen child.

#include <sys/resource.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <string>

#include "check/check_mesh.h"
#include "core/timer.h"
#include "exporters/export.h"
#include "exporters/inp.h"
#include "meshio/read_mesh.h"
#include "phantom/phantom.h"
#include "pipeline/reconstruct.h"
#include "tetmesh/second_order.h"
#include "tetmesh/tetrahedralize.h"
#include "support/bench_main.h"

namespace {

double cpu_seconds(int who) {
  rusage u{};
  getrusage(who, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

double peak_mib(int who) {
  rusage u{};
  getrusage(who, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

}  // namespace

static int run_bench(int argc, char** argv) {
  using namespace ctmesh;
  std::string surface_path, out_path = "/tmp/ctmesh_tetmesh_bench.inp";
  double scale = 2.6, target_tets = 1e6, max_volume = 0, t_err = 3e-6;
  int order = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--surface") surface_path = next();
    else if (a == "--scale") scale = std::atof(next().c_str());
    else if (a == "--t-err") t_err = std::atof(next().c_str());
    else if (a == "--target-tets") target_tets = std::atof(next().c_str());
    else if (a == "--max-volume-mm3") max_volume = std::atof(next().c_str());
    else if (a == "--order") order = std::atoi(next().c_str());
    else if (a == "--out") out_path = next();
    else {
      std::fprintf(stderr, "unknown argument %s (see the header of tetmesh_bench.cpp)\n", a.c_str());
      return 2;
    }
  }

  TriangleMesh surface;
  if (surface_path.empty()) {
    char name[128];
    std::snprintf(name, sizeof name, "tetmesh_bench_vertebra_%.2f_terr%.3g.off", scale, t_err);
    const auto cache = std::filesystem::path(CTMESH_BENCH_CACHE_DIR) / name;
    if (std::filesystem::exists(cache)) {
      surface = meshio::read_mesh(cache);
      std::printf("surface: %s (cached)\n", cache.string().c_str());
    } else {
      phantom::PhantomParams pp;
      pp.shape = phantom::ShapeKind::vertebra;
      pp.dims.scale = scale;
      pp.spacing_mm = {0.352, 0.352, 0.5};
      pp.noise_hu = 20.0;
      Stopwatch clock;
      const auto ph = phantom::make_phantom(pp);
      const double t_phantom = clock.seconds();
      clock.restart();
      pipeline::ReconstructParams p;
      p.segment.threshold = 620.0;
      p.segment.selection = segment::Selection::largest;
      p.surface.cover.t_err = t_err;
      const auto rec = pipeline::run_reconstruction(ph.volume, p);
      surface = rec.mesh;
      std::printf("surface: vertebra phantom scale %.2f, %d x %d x %d voxels (%.1f s), reconstructed (T_err %g) in %.1f s\n", scale,
                  ph.report.dims_vox[0], ph.report.dims_vox[1], ph.report.dims_vox[2], t_phantom, t_err, clock.seconds());
      std::filesystem::create_directories(cache.parent_path());
      exporters::write_mesh(surface, cache, {});
      std::printf("         cached as %s\n", cache.string().c_str());
    }
  } else {
    surface = meshio::read_mesh(surface_path);
    std::printf("surface: %s\n", surface_path.c_str());
  }
  std::printf("         %zu vertices, %zu triangles\n", surface.vertices.size(), surface.triangles.size());

  const double cpu0 = cpu_seconds(RUSAGE_SELF) + cpu_seconds(RUSAGE_CHILDREN);
  Stopwatch total;
  Stopwatch step;
  const auto checked = check::check_mesh(surface, {});
  const auto gate = check::apply_gate(checked, check::GateParams::for_profile(check::Profile::kFem));
  const double t_gate = step.seconds();
  std::printf("fem gate: %s, volume %.1f mm3 (%.2f s)\n", gate.passed ? "passed" : "FAILED", checked.volume_mm3, t_gate);
  for (const auto& v : gate.violations) std::printf("  %s: %s\n", v.rule.c_str(), v.message.c_str());
  if (!gate.passed) return 1;

  tetmesh::TetParams tp;
  tp.max_volume_mm3 = max_volume > 0 ? max_volume : checked.volume_mm3 / target_tets * 2.1;
  const auto r = tetmesh::tetrahedralize(surface, tp);
  const auto& q = r.report.quality;
  std::printf("tetgen %s: %zu nodes, %zu tets, %zu region(s), volume rel. diff %.1e, inverted %zu\n", r.report.switches.c_str(),
              q.nodes, q.tets, r.report.regions, r.report.volume_relative_difference, q.nonpositive_tets);
  std::printf("  radius-edge min/mean/max %.3f / %.3f / %.3f, dihedral min/max %.2f / %.2f deg, volume min/max %.3g / %.3g mm3\n",
              q.radius_edge_min, q.radius_edge_mean, q.radius_edge_max, q.dihedral_min_deg, q.dihedral_max_deg,
              q.volume_min_mm3, q.volume_max_mm3);
  TetMesh mesh = r.mesh;
  double t_second = 0;
  if (order == 2) {
    step.restart();
    const auto so = tetmesh::make_second_order(mesh, {});
    t_second = step.seconds();
    std::printf("second order: %zu mid nodes, %zu curved, %zu kept straight, min Jacobian ratio %.3f\n", so.edges, so.curved,
                so.kept_straight, so.min_jacobian_ratio);
  }
  step.restart();
  exporters::FeExportParams fe;
  fe.source_description = "ctmesh_tetmesh_bench";
  exporters::write_inp(mesh, out_path, fe);
  const double t_inp = step.seconds();
  const double wall = total.seconds();
  const double cpu = cpu_seconds(RUSAGE_SELF) + cpu_seconds(RUSAGE_CHILDREN) - cpu0;
  std::printf("\nstep                     seconds\n");
  std::printf("fem gate (check_mesh)    %7.2f\n", t_gate);
  std::printf("tetgen (child+transfer)  %7.2f\n", r.report.seconds_tetgen);
  std::printf("boundary + regions       %7.2f\n", r.report.seconds_boundary);
  std::printf("tet quality              %7.2f\n", r.report.seconds_quality);
  std::printf("other (input copy)       %7.2f\n",
              r.report.seconds - r.report.seconds_tetgen - r.report.seconds_boundary - r.report.seconds_quality);
  if (order == 2) std::printf("second order             %7.2f\n", t_second);
  std::printf("INP write                %7.2f  (%s, %.1f MiB)\n", t_inp, out_path.c_str(),
              static_cast<double>(std::filesystem::file_size(out_path)) / 1048576.0);
  std::printf("total                    %7.2f  wall (target <= 60), %.2f CPU s (this process + TetGen child)\n", wall, cpu);
  std::printf("peak memory: %.0f MiB this process, %.0f MiB TetGen child\n", peak_mib(RUSAGE_SELF), peak_mib(RUSAGE_CHILDREN));
  std::printf("%s: %zu tets in %.1f s\n", wall <= 60.0 ? "MET" : "OVER", q.tets, wall);
  return wall <= 60.0 ? 0 : 1;
}

int main(int argc, char** argv) {
  return ctmesh::test::bench_main(argc, argv, "Usage: ctmesh_tetmesh_bench [--surface FILE] [--scale S] [--t-err T] [--target-tets N] [--max-volume-mm3 V] [--order 1|2] [--out FILE.inp]\n  ~1 M tetrahedra from a ~200 k-triangle reconstruction, INP included (target <= 60 s)", [&] { return run_bench(argc, argv); });
}
