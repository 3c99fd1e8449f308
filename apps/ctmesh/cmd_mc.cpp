// `ctmesh mc INPUT --threshold HU -o OUT.{stl,ply,obj,off,...}`: the marching-cubes reference
// surface (src/mc) of a CT volume, written in the LPS patient frame (mm).

#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>

#include "check/topology.h"
#include "commands.h"
#include "core/errors.h"
#include "core/timer.h"
#include "exporters/export.h"
#include "io/read_volume.h"
#include "mc/marching_cubes.h"

namespace ctmesh::cli {
namespace {

struct McOptions {
  std::string input;
  std::string output;
  double threshold = 0.0;
  bool binary = false;
  bool keep_largest = false;
  double min_component_mm3 = 0.0;
  bool ascii = false;
  std::string spacing;
  CommonOptions common;
};

std::string fmt(double v, int prec = 6) {
  std::ostringstream s;
  s << std::setprecision(prec) << v;
  return s.str();
}

void run_mc(const McOptions& o) {
  apply_common_options(o.common);
  const Stopwatch total;
  // Refuse a bad output name before the (possibly long) read.
  require_mesh_output(o.output);
  mc::McParams params;
  params.threshold = o.threshold;
  params.mode = o.binary ? mc::McParams::Mode::binary : mc::McParams::Mode::grey;
  params.keep_largest_component = o.keep_largest;
  params.min_component_volume_mm3 = o.min_component_mm3;
  params.validate();

  io::ReadVolumeParams rp;
  if (!o.spacing.empty()) {
    rp.stack_spacing_mm = parse_triple(o.spacing, "--spacing");
    rp.stack_spacing_given = true;
  }
  const Stopwatch read_clock;
  const io::ReadVolumeResult in = io::read_volume(o.input, rp);
  const double read_seconds = read_clock.seconds();
  const Volume& vol = in.volume;

  const mc::McResult r = mc::marching_cubes(vol, params);
  if (r.mesh.empty())
    throw InvalidInput(o.input + ": no surface at threshold " + fmt(o.threshold) + " (no kept component with a voxel >= " +
                       fmt(o.threshold) + ")");
  const TriangleMesh lps = to_patient_frame(r.mesh, vol.grid);
  const check::TopologyReport topo = check::topology(lps);

  exporters::ExportParams ep;
  ep.ascii = o.ascii;
  ep.source_description = "ctmesh mc " + std::filesystem::path(o.input).filename().string() + " at " + fmt(o.threshold) +
                          (vol.unit == ValueUnit::hounsfield ? " HU" : " (raw)") + (o.binary ? " binary" : " grey") +
                          ", LPS";
  ep.title = std::filesystem::path(o.output).stem().string();
  const Stopwatch write_clock;
  exporters::write_mesh(lps, o.output, ep);
  const double write_seconds = write_clock.seconds();

  const int genus_sum = check::genus_sum(topo);
  const bool valid = topo.closed() && topo.manifold() && topo.oriented() && topo.duplicate_faces.count == 0;

  nlohmann::json j;
  j["command"] = "mc";
  j["input"] = o.input;
  j["output"] = o.output;
  j["input_format"] = in.report.format;
  j["value_unit"] = to_string(vol.unit);
  j["grid"] = {{"size", {vol.grid.nx, vol.grid.ny, vol.grid.nz}},
               {"spacing_mm", {vol.grid.spacing_x_mm, vol.grid.spacing_y_mm, vol.grid.mean_slice_step_mm()}},
               {"slice_step_unevenness", vol.grid.slice_step_unevenness()},
               {"mirrored", vol.grid.mirrored()}};
  j["params"] = {{"threshold", params.threshold},
                 {"mode", o.binary ? "binary" : "grey"},
                 {"keep_largest_component", params.keep_largest_component},
                 {"min_component_volume_mm3", params.min_component_volume_mm3}};
  j["mc"] = mc::to_json(r.report);
  j["topology"] = {{"closed", topo.closed()},
                   {"manifold", topo.manifold()},
                   {"oriented", topo.oriented()},
                   {"duplicate_faces", topo.duplicate_faces.count},
                   {"components", topo.component_info.size()},
                   {"genus_sum", genus_sum},
                   {"euler_characteristic", topo.euler_characteristic}};
  j["reader_warnings"] = in.report.warnings;
  j["seconds"] = {{"read", read_seconds}, {"mc", r.report.seconds}, {"write", write_seconds}, {"total", total.seconds()}};

  std::ostringstream h;
  h << "mc: " << o.input << " -> " << o.output << "\n"
    << "  grid " << vol.grid.nx << " x " << vol.grid.ny << " x " << vol.grid.nz << ", threshold " << fmt(params.threshold)
    << (vol.unit == ValueUnit::hounsfield ? " HU" : " (raw units)") << ", " << (o.binary ? "binary" : "grey values") << "\n"
    << "  " << r.report.vertices << " vertices, " << r.report.triangles << " triangles, " << r.report.components_kept
    << " components kept (" << r.report.components_dropped << " dropped)\n"
    << "  area " << fmt(r.report.area_mm2) << " mm2, volume " << fmt(r.report.volume_mm3) << " mm3\n"
    << "  " << (valid ? "closed, 2-manifold, oriented" : "NOT a closed oriented 2-manifold (internal error)")
    << ", genus sum " << genus_sum << "\n"
    << "  extraction " << fmt(r.report.extract_seconds, 3) << " s (" << fmt(r.report.mvoxel_per_second, 4)
    << " Mvoxel/s), total " << fmt(total.seconds(), 3) << " s\n";
  for (const auto& w : in.report.warnings) h << "  warning: " << w << "\n";
  emit_report(o.common, j, h.str());
  if (!valid) {
    std::cerr << "ctmesh mc: " << o.output << ": the surface failed the topology check (this is a bug; see the report)\n";
    throw CLI::RuntimeError(kCheckFailed);
  }
}

}  // namespace

void register_mc(CLI::App& app) {
  auto opts = std::make_shared<McOptions>();
  auto* cmd = app.add_subcommand(
      "mc", "Marching-cubes reference surface of a CT volume: closed, 2-manifold, outward, LPS frame, mm");
  cmd->add_option("input", opts->input, "Volume file or DICOM / image-stack folder (see 'ctmesh info')")->required();
  cmd->add_option("-t,--threshold", opts->threshold,
                  "Iso value in the volume's units (HU for CT); inside = value >= threshold")
      ->required();
  cmd->add_option("-o,--output", opts->output,
                  "Output mesh; format by extension: .stl (binary), .ply, .obj, .off, .3mf, .glb, .gltf")
      ->required();
  cmd->add_flag("--binary", opts->binary,
                "Threshold first and put vertices at edge midpoints (MC on the binary mask); default: grey values");
  cmd->add_flag("--keep-largest", opts->keep_largest, "Keep only the component with the largest volume");
  cmd->add_option("--min-component-mm3", opts->min_component_mm3,
                  "Drop components whose |volume| is below this (mm3, >= 0; default 0 = keep all)");
  cmd->add_flag("--ascii", opts->ascii, "ASCII STL / PLY instead of binary");
  cmd->add_option("--spacing", opts->spacing, "Image stacks only: voxel size X,Y,Z in mm (default 1,1,1)");
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_mc(*opts); });
}

}  // namespace ctmesh::cli
