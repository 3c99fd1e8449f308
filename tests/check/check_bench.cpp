// Benchmark (not a unit test): the full check of a ~2-million-triangle geodesic sphere,
// self-intersections included. Usage: ctmesh_check_bench [frequency=317] [repeats=3]
// 20·317² = 2,009,780 triangles. Prints the best wall time of each phase, and the process CPU
// time: on the shared machine, CPU / 2 is what an idle 2-core machine would take (at best).
#include "check/check_mesh.h"
#include "core/timer.h"
#include "support/shapes.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include "support/bench_main.h"

static int run_bench(int argc, char** argv) {
  const int freq = argc > 1 ? std::atoi(argv[1]) : 317;
  const int repeats = argc > 2 ? std::atoi(argv[2]) : 3;
  ctmesh::Stopwatch build;
  const ctmesh::TriangleMesh m = ctmesh::test::icosphere(50.0, freq);
  std::printf("mesh: %zu triangles, %zu vertices (built in %.2f s)\n", m.triangles.size(), m.vertices.size(),
              build.seconds());
  double best_topo = 1e9, best_nosi = 1e9, best_full = 1e9, best_si = 1e9, cpu_full = 1e9, cpu_nosi = 1e9;
  double best_nonear = 1e9, cpu_nonear = 1e9;
  // Process CPU time over all threads: on a shared, loaded machine wall time overstates the
  // cost; CPU / cores is the wall time an idle machine would give.
  auto cpu = [] { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; };
  ctmesh::check::CheckReport r;
  for (int i = 0; i < repeats; ++i) {
    ctmesh::Stopwatch w;
    const auto t = ctmesh::check::topology(m);
    best_topo = std::min(best_topo, w.seconds());
    ctmesh::check::CheckParams p;
    p.self_intersections = false;
    w.restart();
    double c0 = cpu();
    r = ctmesh::check::check_mesh(m, p);
    best_nosi = std::min(best_nosi, w.seconds());
    cpu_nosi = std::min(cpu_nosi, cpu() - c0);
    // Without the near-contact test (distances of non-adjacent pairs), for its cost.
    ctmesh::check::CheckParams nn;
    nn.near_contact_rel = 0;
    w.restart();
    c0 = cpu();
    r = ctmesh::check::check_mesh(m, nn);
    best_nonear = std::min(best_nonear, w.seconds());
    cpu_nonear = std::min(cpu_nonear, cpu() - c0);
    w.restart();
    c0 = cpu();
    r = ctmesh::check::check_mesh(m);
    best_full = std::min(best_full, w.seconds());
    cpu_full = std::min(cpu_full, cpu() - c0);
    best_si = std::min(best_si, r.self_intersections.seconds);
    if (t.edge_count == 0) return 1;
  }
  const auto g = ctmesh::check::apply_gate(r, ctmesh::check::GateParams::for_profile(ctmesh::check::Profile::kFem));
  std::printf("topology()                 %.3f s\n", best_topo);
  std::printf("check_mesh() without SI    %.3f s\n", best_nosi);
  std::printf("check_mesh() full          %.3f s  (self-intersection part %.3f s, %zu candidate pairs)\n", best_full,
              best_si, r.self_intersections.candidate_pairs);
  std::printf("check_mesh() full CPU time %.3f s (all threads; without SI %.3f s)\n", cpu_full, cpu_nosi);
  std::printf("check_mesh() full without near contacts %.3f s wall, %.3f s CPU\n", best_nonear, cpu_nonear);
  std::printf("fem gate: %s, intersecting pairs %zu\n", g.passed ? "passed" : "FAILED",
              r.self_intersections.intersecting_pairs.count);
  return g.passed ? 0 : 1;
}

int main(int argc, char** argv) {
  return ctmesh::test::bench_main(argc, argv, "Usage: ctmesh_check_bench [FREQUENCY=317] [REPEATS=3]\n  full check of a 20*FREQUENCY^2-triangle geodesic sphere, self-intersections included", [&] { return run_bench(argc, argv); });
}
