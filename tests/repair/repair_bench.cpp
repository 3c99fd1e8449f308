// Benchmark (not a unit test): repair_mesh() on a mesh file, with the pipeline's parameters
// (ReconstructParams::default_repair_params(): fem profile, min_radius_ratio 0.1, min_angle_deg
// 5, shape_radius_ratio 0.3) or with those of `ctmesh repair` (--cli: RepairParams defaults,
// print profile). Prints the wall and process CPU time, the counters, the gate on the output,
// its genus and volume, and a hash of the output's vertex and face arrays (bit-identity across
// builds and thread counts without writing files); -o writes the output as well.
//
// Usage: ctmesh_repair_bench MESH [--cli] [--threads N] [--repeat N] [-o OUT]
#include "check/check_mesh.h"
#include "core/timer.h"
#include "exporters/export.h"
#include "meshio/read_mesh.h"
#include "repair/repair.h"
#include "support/bench_main.h"

#include <tbb/global_control.h>

#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <memory>
#include <string>

namespace {

// FNV-1a over the raw bytes of the vertex and face arrays.
std::uint64_t mesh_hash(const ctmesh::TriangleMesh& m) {
  std::uint64_t h = 1469598103934665603ULL;
  const auto mix = [&h](const void* data, std::size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ULL;
  };
  for (const auto& v : m.vertices) mix(v.data(), 3 * sizeof(double));
  for (const auto& t : m.triangles) mix(t.data(), 3 * sizeof(int));
  return h;
}

// The same over a JSON document without its wall times (keys named "seconds").
std::uint64_t json_hash(nlohmann::json j) {
  std::function<void(nlohmann::json&)> strip = [&](nlohmann::json& x) {
    if (x.is_object()) {
      x.erase("seconds");
      for (auto& [k, v] : x.items()) strip(v);
    } else if (x.is_array()) {
      for (auto& v : x) strip(v);
    }
  };
  strip(j);
  const std::string s = j.dump();
  std::uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ULL;
  return h;
}

int run_bench(int argc, char** argv) {
  using namespace ctmesh;
  if (argc < 2) throw std::runtime_error("usage: ctmesh_repair_bench MESH [--cli] [--threads N] [--repeat N] [-o OUT]");
  std::string input, output;
  bool cli = false;
  int threads = 0, repeat = 1;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--cli") == 0) cli = true;
    else if (std::strcmp(argv[i], "--threads") == 0 && i + 1 < argc) threads = std::atoi(argv[++i]);
    else if (std::strcmp(argv[i], "--repeat") == 0 && i + 1 < argc) repeat = std::atoi(argv[++i]);
    else if (std::strcmp(argv[i], "-o") == 0 && i + 1 < argc) output = argv[++i];
    else input = argv[i];
  }
  std::unique_ptr<tbb::global_control> limit;
  if (threads > 0) limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, threads);
  const TriangleMesh mesh = meshio::read_mesh(input);
  repair::RepairParams p;
  if (!cli) {  // ReconstructParams::default_repair_params()
    p.profile = check::Profile::kFem;
    p.min_radius_ratio = 0.1;
    p.min_angle_deg = 5.0;
    p.shape_radius_ratio = 0.3;
  }
  std::printf("%s: %zu vertices, %zu faces, %s parameters\n", input.c_str(), mesh.vertices.size(), mesh.triangles.size(),
              cli ? "ctmesh repair's" : "the pipeline's");
  repair::RepairResult res;
  double best = 1e300, best_cpu = 1e300;
  for (int r = 0; r < repeat; ++r) {
    const double c0 = static_cast<double>(std::clock()) / CLOCKS_PER_SEC;
    Stopwatch w;
    res = repair::repair_mesh(mesh, p);
    best = std::min(best, w.seconds());
    best_cpu = std::min(best_cpu, static_cast<double>(std::clock()) / CLOCKS_PER_SEC - c0);
  }
  std::printf("%s", repair::format_report(res.report).c_str());
  const check::TopologyReport& t = res.check.topology;
  int without = 0;
  const int genus = check::genus_sum(t, &without);
  const check::GateResult print = check::apply_gate(res.check, check::GateParams::for_profile(check::Profile::kPrint));
  const check::GateResult fem = check::apply_gate(res.check, check::GateParams::for_profile(check::Profile::kFem));
  std::printf("output: %zu faces, %d components, genus %d (%d without), volume %.6f mm3, rho min %.4f p5 %.4f, "
              "min angle %.3f deg\n",
              res.mesh.triangles.size(), t.components.count, genus, without, res.check.volume_mm3,
              res.check.quality.radius_ratio_min, res.check.quality.radius_ratio_p5, res.check.quality.min_angle_deg);
  std::printf("gate print %s, fem %s", print.passed ? "PASSED" : "FAILED", fem.passed ? "PASSED" : "FAILED");
  for (const auto& v : fem.violations) std::printf(" [%s]", v.rule.c_str());
  nlohmann::json gates = {check::to_json(res.report.input_gate), check::to_json(res.report.output_gate)};
  std::printf("\nhash %016llx, of the reported check %016llx, of the gates %016llx\n",
              static_cast<unsigned long long>(mesh_hash(res.mesh)), static_cast<unsigned long long>(json_hash(check::to_json(res.check))),
              static_cast<unsigned long long>(json_hash(gates)));
  std::printf("of which full checks in rounds %.3f s, quick checks %.3f s, input/output checks %.3f s\n", res.report.check_seconds,
              res.report.quick_check_seconds, res.report.final_check_seconds);
  std::printf("time %.3f s wall, %.3f s cpu (best of %d, threads %d)\n", best, best_cpu, repeat, threads);
  if (!output.empty()) exporters::write_mesh(res.mesh, output);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return ctmesh::test::bench_main(argc, argv, "ctmesh_repair_bench MESH [--cli] [--threads N] [--repeat N] [-o OUT]",
                                  [&] { return run_bench(argc, argv); });
}
