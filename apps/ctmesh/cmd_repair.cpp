// `ctmesh repair MESH -o OUT [--max-hole-mm X] [--min-component-mm3 X] [--merge-tolerance-mm X]`:
// repairs a triangle mesh (repair/repair.h), writes it through exporters::write_mesh, reports
// what changed, then reads the written file back and applies the gate to it (so that the
// precision of the output format is part of the verdict). Exit 0 when the written mesh passes
// the gate, 1 when it does not (the file is still written; the report says which rule), 2 for
// bad input, 3 when the output cannot be written.

#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

#include "check/check_mesh.h"
#include "commands.h"
#include "core/errors.h"
#include "exporters/export.h"
#include "meshio/read_mesh.h"
#include "repair/repair.h"

namespace ctmesh::cli {

namespace {

struct RepairOptions {
  std::string input;
  std::string output;
  std::string profile = "print";
  bool ascii = false;
  repair::RepairParams params;
  CommonOptions common;
};

void run_repair(RepairOptions& o) {
  apply_common_options(o.common);
  o.params.profile = check::parse_profile(o.profile);
  o.params.validate();
  require_mesh_output(o.output);
  const std::filesystem::path out(o.output);

  const TriangleMesh mesh = meshio::read_mesh(o.input);
  const repair::RepairResult result = repair::repair_mesh(mesh, o.params);
  exporters::ExportParams ep;
  ep.ascii = o.ascii;
  ep.source_description = "ctmesh repair " + o.input;
  exporters::write_mesh(result.mesh, out, ep);

  // The gate on the file as written.
  const check::CheckReport written = check::check_mesh(meshio::read_mesh(out), o.params.check);
  const check::GateResult gate = check::apply_gate(written, check::GateParams::for_profile(o.params.profile));

  nlohmann::json j;
  j["input"] = o.input;
  j["output"] = o.output;
  j["repair"] = repair::to_json(result.report);
  j["output_check"] = check::to_json(written);
  j["gate"] = check::to_json(gate);
  std::string human = "repair " + o.input + " -> " + o.output + "\n" + repair::format_report(result.report);
  human += "gate (" + o.profile + ") on the written file: " + std::string(gate.passed ? "PASSED" : "FAILED") + "\n";
  for (const auto& v : gate.violations) human += "  FAIL " + v.rule + ": " + v.message + "\n";
  emit_report(o.common, j, human);
  if (!gate.passed) {
    if (o.common.quiet && !o.common.json)
      std::cerr << "ctmesh: " << o.output << ": gate '" << o.profile << "' failed after repair: "
                << gate.violations.front().rule << ": " << gate.violations.front().message << "\n";
    throw CLI::RuntimeError(kCheckFailed);
  }
}

}  // namespace

void register_repair(CLI::App& app) {
  auto opts = std::make_shared<RepairOptions>();
  auto* cmd = app.add_subcommand("repair", "Repair a triangle mesh (merge, fins, non-manifold vertices, holes, "
                                           "orientation, tiny shells, self-intersections), write it and gate it; "
                                           "exit 1 when the written mesh still fails the gate");
  cmd->add_option("mesh", opts->input, "Triangle mesh: .stl, .ply, .obj or .off")->required();
  cmd->add_option("-o,--output", opts->output, "Repaired mesh (.stl, .ply, .obj, .off, .3mf, .glb, .gltf)")->required();
  cmd->add_option("--max-hole-mm", opts->params.max_hole_perimeter_mm,
                  "Fill holes of the input up to this perimeter in mm; 0 fills none (holes opened by the repair are "
                  "always filled)")
      ->capture_default_str();
  cmd->add_option("--min-component-mm3", opts->params.min_component_volume_mm3,
                  "Remove components (other than the largest) below this |volume| in mm^3, or below "
                  "--min-component-fraction of the largest")
      ->capture_default_str();
  cmd->add_option("--min-component-fraction", opts->params.min_component_fraction, "See --min-component-mm3, [0, 1)")
      ->capture_default_str();
  cmd->add_option("--merge-tolerance-mm", opts->params.merge_tolerance_mm,
                  "Merge vertices closer than this (mm); 0 merges exact duplicates only")
      ->capture_default_str();
  cmd->add_option("--max-si-rounds", opts->params.max_self_intersection_rounds,
                  "Remove-and-refill rounds for self-intersections, [0, 20]; 0 leaves them")
      ->capture_default_str();
  cmd->add_option("--min-radius-ratio", opts->params.min_radius_ratio,
                  "Also fix faces whose radius ratio is below this (cap flips, edge collapses), [0, 0.5]; 0 fixes "
                  "degenerate faces only")
      ->capture_default_str();
  cmd->add_option("--min-angle-deg", opts->params.min_angle_deg,
                  "Also fix faces whose smallest angle is below this (degrees), [0, 30]; 0: off")
      ->capture_default_str();
  cmd->add_option("--profile", opts->profile,
                  "Gate the repair aims at and applies to the output: print or fem (fem also removes near "
                  "self-intersections; its shape thresholds are checked, not repaired)")
      ->check(CLI::IsMember({"print", "fem"}))
      ->capture_default_str();
  cmd->add_flag("--ascii", opts->ascii, "Text STL / PLY instead of binary");
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_repair(*opts); });
}

}  // namespace ctmesh::cli
