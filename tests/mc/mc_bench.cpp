// ctmesh_mc_bench [NX NY NZ] [--repeat N]: marching-cubes throughput on a synthetic CT-like
// volume (default 512 x 512 x 300 at 0.7 x 0.7 x 1.0 mm): air, a soft-tissue body, a
// "spine" of cortical shells with cancellous cores and a ring of "ribs", grey values in HU.
// Prints Mvoxel/s of the extraction (best of the repeats) for grey and binary modes; exits 1
// when the grey figure is below the 50 Mvoxel/s target. Not a ctest (too heavy for CI).
// Also prints the process CPU time of the run, so that a figure measured on a loaded machine
// can be read as "Mvoxel per CPU-second" (x 2 for two idle cores).
#include <tbb/parallel_for.h>

#include <ctime>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "core/volume.h"
#include "mc/marching_cubes.h"
#include "support/bench_main.h"

static int run_bench(int argc, char** argv) {
  int n[3] = {512, 512, 300};
  int repeat = 3, a = 0;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--repeat") == 0 && i + 1 < argc) repeat = std::atoi(argv[++i]);
    else if (a < 3) n[a++] = std::atoi(argv[i]);
  }
  using namespace ctmesh;
  Volume v;
  v.grid = Grid::uniform(n[0], n[1], n[2], 0.7, 0.7, 1.0);
  v.values.resize(v.grid.voxel_count());
  const double cx = n[0] * 0.35, cy = n[1] * 0.35;
  tbb::parallel_for(0, n[2], [&](int k) {
    for (int j = 0; j < n[1]; ++j)
      for (int i = 0; i < n[0]; ++i) {
        const double x = i * 0.7 - cx, y = j * 0.7 - cy, z = k * 1.0;
        float hu = -1000.0f;
        const double body = std::hypot(x / 160.0, y / 110.0);
        if (body < 1.0) hu = 40.0f;
        // Vertebral bodies every 30 mm: cortical shell (radius 20 mm, 2 mm thick) around cancellous bone.
        const double dz = std::fmod(z, 30.0) - 15.0;
        const double r = std::sqrt((x * x + (y - 40) * (y - 40)) / 400.0 + dz * dz / 144.0);
        if (r < 1.0) hu = r > 0.9 ? 900.0f : 250.0f + 30.0f * float(std::sin(x * 0.9) * std::cos(y * 0.7));
        // Ribs: a thin elliptic tube ring around the body, modulated along z.
        const double ring = std::hypot(x / 140.0, y / 95.0) - 1.0;
        const double rz = std::fmod(z, 25.0) - 12.5;
        if (ring * ring * 140.0 * 140.0 + rz * rz < 16.0) hu = 700.0f;
        v.values[v.grid.index(i, j, k)] = hu;
      }
  });
  int status = 0;
  for (const auto mode : {mc::McParams::Mode::grey, mc::McParams::Mode::binary}) {
    mc::McParams p;
    p.threshold = 200.0;
    p.mode = mode;
    double best = 0.0, seconds = 0.0, best_cpu = 1e30;
    mc::McReport rep;
    for (int r = 0; r < repeat; ++r) {
      std::timespec c0{}, c1{};
      clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
      const auto res = mc::marching_cubes(v, p);
      clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
      best_cpu = std::min(best_cpu, double(c1.tv_sec - c0.tv_sec) + 1e-9 * double(c1.tv_nsec - c0.tv_nsec));
      if (res.report.mvoxel_per_second > best) {
        best = res.report.mvoxel_per_second;
        seconds = res.report.extract_seconds;
        rep = res.report;
      }
    }
    std::printf("%s: %d x %d x %d = %.1f Mvoxel, %zu triangles, %d components, extraction %.3f s = %.1f Mvoxel/s "
                "(total with filters/measures %.3f s; CPU time of the whole call %.3f s = %.1f Mvoxel per CPU-second)\n",
                mode == mc::McParams::Mode::grey ? "grey  " : "binary", n[0], n[1], n[2], double(rep.voxels) / 1e6,
                rep.triangles, rep.components, seconds, best, rep.seconds, best_cpu, double(rep.voxels) / best_cpu / 1e6);
    if (mode == mc::McParams::Mode::grey && best < 50.0) status = 1;
  }
  return status;
}

int main(int argc, char** argv) {
  return ctmesh::test::bench_main(argc, argv, "Usage: ctmesh_mc_bench [NX NY NZ] [--repeat N]\n  marching-cubes throughput on a synthetic CT-like volume (default 512 x 512 x 300)", [&] { return run_bench(argc, argv); });
}
