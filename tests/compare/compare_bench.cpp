// ctmesh_compare_bench [FREQUENCY]: compare_meshes() on two ~1 M-triangle meshes (default
// frequency 224: 20·224² = 1 003 520 triangles each) with the default sampling (20 per mm²
// plus vertices, symmetric). The reference is an icosphere of radius 63 mm (mean triangle area
// ≈ 0.05 mm², like a marching-cubes bone surface at 0.35 mm pixels); the other mesh is the same
// sphere rotated by 5° and perturbed radially by seeded noise (σ 0.05 mm), so closest points
// are not at vertices. Prints the figures and the wall time; the target is ≤ 10 s on 2 cores.
#include <tbb/info.h>

#include <Eigen/Geometry>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "compare/compare.h"
#include "support/shapes.h"
#include "support/bench_main.h"

static int run_bench(int argc, char** argv) {
  using namespace ctmesh;
  const int freq = argc > 1 ? std::atoi(argv[1]) : 224;
  const auto t0 = std::chrono::steady_clock::now();
  const TriangleMesh ref = test::icosphere(63.0, freq);
  TriangleMesh mesh = ref;
  const Eigen::Matrix3d rot = Eigen::AngleAxisd(5.0 * 3.14159265358979 / 180.0, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  std::mt19937 rng(1);
  std::normal_distribution<double> g(0.0, 0.05);
  for (auto& v : mesh.vertices) {
    v = rot * v;
    v += g(rng) * v.normalized();
  }
  const double build = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("meshes: %zu and %zu triangles (built in %.2f s), %d threads\n", ref.triangles.size(), mesh.triangles.size(),
              build, tbb::info::default_concurrency());
  const compare::NamedMesh r{"reference", &ref};
  const auto t1 = std::chrono::steady_clock::now();
  const compare::CompareReport rep = compare::compare_meshes({{"noisy", &mesh}}, &r, nullptr, {});
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  const auto& row = rep.rows[1];
  std::printf("d(S->R): max %.4f mean %.4f RMS %.4f mm over %zu area + %zu vertex samples (%.2f s)\n", row.to_reference->max_mm,
              row.to_reference->mean_mm, row.to_reference->rms_mm, row.to_reference->area_samples,
              row.to_reference->vertex_samples, row.to_reference->seconds);
  std::printf("d(R->S): max %.4f mean %.4f RMS %.4f mm (%.2f s); symmetric H %.4f mm\n", row.from_reference->max_mm,
              row.from_reference->mean_mm, row.from_reference->rms_mm, row.from_reference->seconds, *row.symmetric_mm);
  std::printf("reference row (measures) %.2f s, mesh row %.2f s\n", rep.rows[0].seconds, row.seconds);
  std::printf("compare_meshes total: %.2f s (target <= 10 s on 2 cores): %s\n", secs, secs <= 10.0 ? "OK" : "SLOW");
  return 0;
}

int main(int argc, char** argv) {
  return ctmesh::test::bench_main(argc, argv, "Usage: ctmesh_compare_bench [FREQUENCY=224]\n  compare_meshes() on two 20*FREQUENCY^2-triangle spheres (target <= 10 s on 2 cores)", [&] { return run_bench(argc, argv); });
}
