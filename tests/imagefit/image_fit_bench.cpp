// ctmesh_image_fit_bench: stage H0 alone on a given surface, for the validation of the model
// check on real scans (docs/image_fit.md). Not a ctest.
// Usage: ctmesh_image_fit_bench VOLUME MESH SIGMA_MM SIGMA_AXIAL_MM THRESHOLD [REPORT.json] [OUT.ply]
//   MESH in the LPS patient frame, e.g. `ctmesh reconstruct VOLUME --no-image-fit --no-repair
//   --gate none -o MESH.ply` (the surface stages' output); SIGMA_* the edge's blur as the
//   pipeline passes it (its report's psf_estimate sigma_mm / sigma_axial_mm); THRESHOLD marks
//   foreign bone, as in the pipeline. Prints the fit's summary line, its time and the regions'
//   verdicts; REPORT.json gets the whole report, OUT.ply the fitted mesh (LPS).
#include "core/timer.h"
#include "exporters/export.h"
#include "imagefit/image_fit.h"
#include "io/read_volume.h"
#include "meshio/read_mesh.h"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <string>

using namespace ctmesh;

int main(int argc, char** argv) {
  if (argc < 6) {
    std::fprintf(stderr, "usage: %s VOLUME MESH SIGMA_MM SIGMA_AXIAL_MM THRESHOLD [REPORT.json] [OUT.ply]\n", argv[0]);
    return 2;
  }
  const Volume volume = io::read_volume(argv[1]).volume;
  const TriangleMesh mesh = to_grid_frame(meshio::read_mesh(argv[2]), volume.grid);
  imagefit::ImageFitParams p;
  p.sigma_mm = std::atof(argv[3]);
  p.sigma_axial_mm = std::atof(argv[4]);
  p.foreign_above = std::atof(argv[5]);
  Stopwatch clock;
  const imagefit::ImageFitResult r = imagefit::fit_to_image(mesh, volume, p);
  const auto& rep = r.report;
  std::printf("%s: %s (%.2f s)\n", argv[2], rep.run ? rep.why.c_str() : ("not run: " + rep.skipped_because).c_str(),
              clock.seconds());
  std::printf("levels: tissue %.1f, contrast %.1f; mean shift %+.3f mm over all vertices, %zu clamped, volume change %+.1f mm3\n",
              rep.tissue_level, rep.bone_contrast, rep.mean_shift_mm, rep.shifts_clamped, rep.volume_change_mm3);
  std::map<std::string, std::size_t> verdicts;
  for (const auto& g : rep.regions) {
    std::string why = g.fitted ? "fitted" : g.refused_because.substr(0, g.refused_because.find(" ("));
    if (why.rfind("levels off", 0) == 0) why = why.substr(0, why.find(':'));
    ++verdicts[why];
  }
  for (const auto& [why, n] : verdicts) std::printf("  %5zu regions: %s\n", n, why.c_str());
  if (argc > 6) std::ofstream(argv[6]) << imagefit::to_json(rep).dump(1) << "\n";
  if (argc > 7) exporters::write_mesh(to_patient_frame(r.mesh, volume.grid), argv[7]);
  return 0;
}
