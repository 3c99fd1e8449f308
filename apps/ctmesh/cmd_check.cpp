// `ctmesh check MESH [--profile print|fem] [thresholds...]`: verifies a triangle mesh
// (check/check_mesh.h) and applies the quality gate. Exit 0 when the gate passes, 1 when it
// fails (the report names each failed rule and where), 2 when the file cannot be read.

#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "check/check_mesh.h"
#include "commands.h"
#include "core/errors.h"
#include "meshio/read_mesh.h"

namespace ctmesh::cli {

namespace {

struct CheckOptions {
  std::string input;
  std::string profile = "print";
  double min_radius_ratio = -1;     // < 0: profile default
  double min_radius_ratio_p5 = -1;
  double min_angle_deg = -1;
  std::vector<std::string> ignore;  // rules switched off
  bool no_self_intersections = false;
  check::CheckParams params;
  CommonOptions common;
};

void run_check(CheckOptions& o) {
  apply_common_options(o.common);
  check::GateParams gate = check::GateParams::for_profile(check::parse_profile(o.profile));
  if (o.min_radius_ratio >= 0) gate.min_radius_ratio = o.min_radius_ratio;
  if (o.min_radius_ratio_p5 >= 0) gate.min_radius_ratio_p5 = o.min_radius_ratio_p5;
  if (o.min_angle_deg >= 0) gate.min_angle_deg = o.min_angle_deg;
  for (const auto& rule : o.ignore) {
    if (rule == "closed") gate.require_closed = false;
    else if (rule == "manifold") gate.require_manifold = false;
    else if (rule == "oriented") gate.require_oriented = false;
    else if (rule == "self_intersections") gate.require_no_self_intersections = false;
    else if (rule == "near_folds") gate.require_no_near_folds = false;
    else if (rule == "near_contacts") gate.require_no_near_contacts = false;
    else if (rule == "degenerate") gate.require_no_degenerate = false;
    else if (rule == "tiny_shells") gate.require_no_tiny_shells = false;
    else
      throw InvalidParameter("--ignore: unknown rule '" + rule +
                             "' (closed, manifold, oriented, self_intersections, near_folds, near_contacts, degenerate, tiny_shells)");
  }
  o.params.self_intersections = !o.no_self_intersections;
  if (o.no_self_intersections) gate.require_no_self_intersections = false;
  gate.validate();
  o.params.validate();

  const TriangleMesh mesh = meshio::read_mesh(o.input);
  const check::CheckReport report = check::check_mesh(mesh, o.params);
  const check::GateResult result = check::apply_gate(report, gate);

  nlohmann::json j;
  j["input"] = o.input;
  j["report"] = check::to_json(report);
  j["gate"] = check::to_json(result);
  emit_report(o.common, j, o.input + "\n" + check::format_report(report, &result));
  if (!result.passed) {
    if (o.common.quiet && !o.common.json)
      std::cerr << "ctmesh: " << o.input << ": gate '" << o.profile << "' failed: " << result.violations.front().rule
                << ": " << result.violations.front().message << "\n";
    throw CLI::RuntimeError(kCheckFailed);
  }
}

}  // namespace

void register_check(CLI::App& app) {
  auto opts = std::make_shared<CheckOptions>();
  auto* cmd = app.add_subcommand("check", "Verify a triangle mesh (topology, orientation, self-intersections, quality) "
                                          "and apply a quality gate; exit 1 when the gate fails");
  cmd->add_option("mesh", opts->input, "Triangle mesh: .stl, .ply, .obj or .off")->required();
  cmd->add_option("--profile", opts->profile,
                  "Gate: print (closed, manifold, oriented outward, no self-intersections, no degenerate faces, no "
                  "tiny shells) or fem (print + radius ratio min >= 0.1 and 5th percentile >= 0.4, min angle >= 5 deg, "
                  "no near folds or near contacts); default print")
      ->check(CLI::IsMember({"print", "fem"}));
  cmd->add_option("--min-radius-ratio", opts->min_radius_ratio, "Gate: minimum radius ratio, [0, 1]; 0 disables (fem 0.1)");
  cmd->add_option("--min-radius-ratio-p5", opts->min_radius_ratio_p5,
                  "Gate: minimum 5th percentile of radius ratio, [0, 1]; 0 disables (fem 0.4)");
  cmd->add_option("--min-angle", opts->min_angle_deg, "Gate: minimum angle in degrees, [0, 60]; 0 disables (fem 5)");
  cmd->add_option("--ignore", opts->ignore,
                  "Gate rules to switch off (repeatable): closed, manifold, oriented, self_intersections, near_folds, "
                  "near_contacts, degenerate, tiny_shells");
  cmd->add_flag("--no-self-intersections", opts->no_self_intersections,
                "Skip the self-intersection test (faster; the gate then ignores that rule)");
  cmd->add_option("--degenerate-radius-ratio", opts->params.degenerate_radius_ratio,
                  "A face with radius ratio below this is degenerate, [0, 1) (default 1e-3)");
  cmd->add_option("--degenerate-area", opts->params.degenerate_area_mm2,
                  "A face with area below this (mm^2) is degenerate (default 1e-10)");
  cmd->add_option("--tiny-shell-volume", opts->params.tiny_shell_volume_mm3,
                  "Components below this |volume| in mm^3 are tiny shells (default 1)");
  cmd->add_option("--tiny-shell-fraction", opts->params.tiny_shell_fraction,
                  "... or below this fraction of the largest |volume|, [0, 1) (default 1e-3); the larger wins");
  cmd->add_option("--near-fold", opts->params.near_fold_deg,
                  "Edge-adjacent faces folded to less than this angle (deg) are near self-intersections, [0, 90] "
                  "(default 0.1, TetGen's tolerance)");
  cmd->add_option("--near-contact-mm", opts->params.near_contact_mm,
                  "Faces sharing no vertex closer than this (mm) are near contacts (default 0; the larger of this and "
                  "--near-contact-rel wins)");
  cmd->add_option("--near-contact-rel", opts->params.near_contact_rel,
                  "... or closer than this fraction of the bounding-box diagonal, [0, 0.01] (default 1e-6)");
  cmd->add_option("--bins", opts->params.radius_ratio_bins, "Radius-ratio histogram bins, 1..1000 (default 10)");
  cmd->add_option("--max-examples", opts->params.max_examples, "Located examples kept per check (default 10)");
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_check(*opts); });
}

}  // namespace ctmesh::cli
