// ctmesh_reconstruct_bench: end-to-end timing of the reconstruction (issue 3's speed target:
// a 512 x 512 x 300 phantom at 0.352 x 0.352 x 0.5 mm, threshold segmentation, reading the
// volume to writing the STL, <= 6 s on 2 cores, peak RSS <= 3 GiB). Not a ctest.
// Usage: ctmesh_reconstruct_bench [phantom] [parts1] [parts2] [parts4] [headsq] [totalseg] [lidc2]
//        [head] [--size NX NY NZ] [--shape NAME] [--chan-vese]   (default: phantom totalseg)
// parts1 / parts2 / parts4: issue 26's many-part phantoms, 45 / 90 / 180 vertebra-like parts
// (phantom::make_many_part_phantom, seed 3, supersample 2) in 512 x 512 x 300 at 0.352 x 0.352 x
// 0.5 mm, threshold 620; head: philips_head_phantom/dicom_1mm at 400 HU without PSF
// compensation. Peak RSS is the process's so far: run one case per process to read it per case.
// Per case: read / segment / points / normals / bilateral / blur / carrier / surface (cover, dual,
// optimise) / check / write times, triangles, print-gate result, volume against the carrier
// (marching cubes of the selected mask), radius ratio min / mean, process CPU time, peak RSS.
#include "check/check_mesh.h"
#include "core/timer.h"
#include "exporters/export.h"
#include "io/read_volume.h"
#include "io/write_nrrd.h"
#include "phantom/phantom.h"
#include "pipeline/reconstruct.h"
#include "support/test_paths.h"

#include <sys/resource.h>

#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <string>
#include <vector>
#include "support/bench_main.h"

using namespace ctmesh;

namespace {

double cpu_seconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }
double peak_rss_mib() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

void run_case(const std::string& name, const std::filesystem::path& input, double threshold, bool chan_vese,
              double psf_sigma_mm = -1.0) {
  if (!std::filesystem::exists(input)) {
    std::printf("%s: skipped, %s not present\n", name.c_str(), input.string().c_str());
    return;
  }
  const double cpu0 = cpu_seconds();
  Stopwatch total;
  Stopwatch sw;
  const Volume vol = io::read_volume(input).volume;
  const double t_read = sw.seconds();
  pipeline::ReconstructParams p;
  p.segment.threshold = threshold;
  if (chan_vese) p.segment.method = segment::Method::chan_vese;
  if (psf_sigma_mm >= 0.0) {  // as `--psf-sigma-mm S`: given, or 0 = none
    p.psf_mode = pipeline::ReconstructParams::PsfMode::off;
    p.blur.psf_sigma_mm = psf_sigma_mm;
  }
  const pipeline::ReconstructResult r = pipeline::run_reconstruction(vol, p);
  sw.restart();
  const std::filesystem::path out = std::filesystem::temp_directory_path() / ("ctmesh_bench_" + name + ".stl");
  exporters::write_mesh(r.mesh, out);
  const double t_write = sw.seconds();
  const double t_total = total.seconds();
  const auto& rep = r.report;
  const check::GateResult gate = check::apply_gate(rep.check, check::GateParams::for_profile(check::Profile::kPrint));
  std::printf("%s (%d x %d x %d, %s): total %.2f s wall, %.2f s CPU, peak RSS %.0f MiB\n", name.c_str(), vol.grid.nx,
              vol.grid.ny, vol.grid.nz, chan_vese ? "chan-vese" : "threshold", t_total, cpu_seconds() - cpu0,
              peak_rss_mib());
  std::printf("  %.4f s per 1000 output triangles (%zu)\n", 1000.0 * t_total / static_cast<double>(std::max<std::size_t>(rep.triangles, 1)),
              rep.triangles);
  std::printf("  read %.2f | segment %.2f | points %.2f | normals %.2f | bilateral %.2f | blur %.2f | carrier %.2f | surface %.2f "
              "(cover %.2f, dual %.2f, optimise %.2f) | check %.2f | write %.2f s\n",
              t_read, rep.seconds_segment, rep.seconds_points, rep.seconds_normals, rep.seconds_bilateral,
              rep.seconds_blur, rep.seconds_carrier, rep.seconds_surface, rep.surface.cover.seconds, rep.surface.connectivity.seconds,
              rep.surface.optimize.seconds, rep.seconds_check, t_write);
  const auto& q = rep.check.quality;
  std::printf("  points %zu, spheres %zu, triangles %zu (carrier %zu, %.2fx), gate %s", rep.points_filtered,
              rep.surface.cover.spheres, rep.triangles, rep.carrier.triangles,
              static_cast<double>(rep.triangles) / static_cast<double>(std::max<std::size_t>(rep.carrier.triangles, 1)),
              gate.passed ? "PASS" : "FAIL");
  for (const auto& v : gate.violations) std::printf(" [%s: %s]", v.rule.c_str(), v.message.c_str());
  std::printf("\n  volume %.1f mm3 vs carrier %.1f mm3 (%+.2f %%), radius ratio min %.3f mean %.3f, "
              "self-intersections dual %zu -> optimised %zu -> left %zu, tiny shells dropped %zu\n",
              rep.check.volume_mm3, rep.carrier.volume_mm3,
              100.0 * (rep.check.volume_mm3 / rep.carrier.volume_mm3 - 1.0), q.radius_ratio_min, q.radius_ratio_mean,
              rep.surface.optimize.self_intersections_dual, rep.surface.optimize.self_intersections_found,
              rep.surface.optimize.self_intersections_left, rep.tiny_shells_dropped);
  std::fflush(stdout);
  std::filesystem::remove(out);
}

}  // namespace

static int run_bench(int argc, char** argv) {
  std::vector<std::string> cases;
  int n[3] = {512, 512, 300};
  std::string shape = "vertebra";
  bool chan_vese = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--size") == 0 && i + 3 < argc) {
      for (int a = 0; a < 3; ++a) n[a] = std::atoi(argv[++i]);
    } else if (std::strcmp(argv[i], "--shape") == 0 && i + 1 < argc) {
      shape = argv[++i];
    } else if (std::strcmp(argv[i], "--chan-vese") == 0) {
      chan_vese = true;
    } else {
      cases.push_back(argv[i]);
    }
  }
  if (cases.empty()) cases = {"phantom", "totalseg"};
  const auto data = test::shared_data_dir();
  for (const auto& c : cases) {
    if (c == "phantom") {
      phantom::PhantomParams pp;
      pp.shape = phantom::shape_kind_from_string(shape);
      pp.spacing_mm = {0.352, 0.352, 0.5};
      pp.dims_vox = {n[0], n[1], n[2]};
      pp.noise_hu = 20.0;
      pp.seed = 3;
      const phantom::PhantomResult ph = phantom::make_phantom(pp);
      const auto path = std::filesystem::temp_directory_path() / "ctmesh_bench_phantom.nrrd";
      io::WriteNrrdParams wp;
      wp.gzip = false;
      io::write_nrrd(ph.volume, path, wp);  // not timed: the bench starts from the file
      run_case("phantom-" + shape, path, 620.0, chan_vese);
      std::filesystem::remove(path);
    } else if (c == "parts1" || c == "parts2" || c == "parts4") {
      phantom::ManyPartsParams mp;
      mp.parts = 45 * (c[5] - '0');
      mp.base.seed = 3;
      mp.base.supersample = 2;
      mp.base.margin_mm = 4.0;  // the volumes of `ctmesh phantom --parts` (its --margin-mm default), as scale_bench.sh makes them
      const auto path = std::filesystem::temp_directory_path() / "ctmesh_bench_parts.nrrd";
      {  // not timed, and freed before the run: the bench starts from the file
        const phantom::ManyPartsResult ph = phantom::make_many_part_phantom(mp);
        io::WriteNrrdParams wp;
        wp.gzip = false;
        io::write_nrrd(ph.volume, path, wp);
      }
      run_case(c + "-" + std::to_string(mp.parts), path, 620.0, chan_vese);
      std::filesystem::remove(path);
    } else if (c == "head") {
      run_case(c, data / "philips_head_phantom" / "dicom_1mm", 400.0, chan_vese, 0.0);
    } else if (c == "headsq") {
      run_case(c, data / "vtk_headsq" / "headsq.nrrd", 1150.0, chan_vese);
    } else if (c == "totalseg") {
      run_case(c, data / "totalseg_abdomen_dicom" / "dicom_uncompressed", 200.0, chan_vese);
    } else if (c == "lidc2") {
      run_case(c, data / "lidc2_chest" / "lidc2.nrrd", 120.0, chan_vese);
    } else {
      std::fprintf(stderr, "unknown case %s\n", c.c_str());
      return 2;
    }
  }
  return 0;
}

int main(int argc, char** argv) {
  return ctmesh::test::bench_main(argc, argv, "Usage: ctmesh_reconstruct_bench [phantom] [parts1] [parts2] [parts4] [headsq] [totalseg] [lidc2] [head] [--size NX NY NZ] [--shape NAME] [--chan-vese]\n  end-to-end reconstruction timing per stage, peak RSS (default: phantom totalseg)", [&] { return run_bench(argc, argv); });
}
