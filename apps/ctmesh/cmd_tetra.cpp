// `ctmesh tetra SURFACE -o OUT.{inp,vtu,msh} ...`: the fem gate on the surface, then
// TetGen (tetmesh/tetrahedralize.h), optional second-order elements and HU-based
// materials, then the FE writers (exporters/export_tets.h). A surface that fails the
// gate is refused (exit 1) with the gate's findings, and nothing is written. With --repair
// the surface goes through repair/repair.h first (aimed at the same gate) and the report
// says what it changed.

#include <filesystem>
#include <iostream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "check/check_mesh.h"
#include "commands.h"
#include "core/errors.h"
#include "core/timer.h"
#include "exporters/export_tets.h"
#include "io/read_volume.h"
#include "meshio/read_mesh.h"
#include "repair/repair.h"
#include "tetmesh/materials.h"
#include "tetmesh/second_order.h"
#include "tetmesh/tetrahedralize.h"

namespace ctmesh::cli {
namespace {

struct TetraOptions {
  std::string input;
  std::vector<std::string> outputs;
  tetmesh::TetParams tet;
  bool no_preserve_surface = false;
  int order = 1;
  std::string gate = "fem";
  std::string volume;
  int materials = 0;
  double youngs_mpa = 17000.0;
  double poisson = 0.3;
  bool repair = false;
  CommonOptions common;
};

void run_tetra(TetraOptions o) {
  apply_common_options(o.common);
  if (o.order != 1 && o.order != 2) throw InvalidParameter("--order must be 1 or 2");
  if (o.materials < 0) throw InvalidParameter("--materials must be >= 0");
  if (o.materials > 0 && o.volume.empty()) throw InvalidParameter("--materials needs --volume CT");
  for (const auto& out : o.outputs) {
    exporters::FeExportParams probe;
    const std::filesystem::path p(out);
    const auto ext = lower_extension(p);
    const auto supported = exporters::supported_tet_extensions();
    if (std::find(supported.begin(), supported.end(), ext) == supported.end())
      throw InvalidParameter("-o " + out + ": unsupported volume-mesh format (use .inp, .vtu or .msh)");
    const auto dir = p.has_parent_path() ? p.parent_path() : std::filesystem::path(".");
    if (!std::filesystem::is_directory(dir)) throw IoError(out + ": output folder " + dir.string() + " does not exist");
  }
  o.tet.preserve_surface = !o.no_preserve_surface;
  o.tet.validate();
  Stopwatch total;
  nlohmann::json report;
  report["input"] = o.input;

  TriangleMesh surface = meshio::read_mesh(o.input);
  std::string repair_line;
  if (o.repair) {
    repair::RepairParams rp;
    rp.profile = o.gate == "none" ? check::Profile::kPrint : check::parse_profile(o.gate);
    auto repaired = repair::repair_mesh(surface, rp);
    report["repair"] = repair::to_json(repaired.report);
    const auto& rr = repaired.report;
    repair_line = "  repaired before the gate: " +
                  (rr.changed ? std::to_string(rr.input_faces) + " -> " + std::to_string(rr.output_faces) + " faces, " +
                                    std::to_string(rr.holes_filled) + " holes filled, " +
                                    std::to_string(rr.self_intersecting_faces_removed) +
                                    " self-intersecting faces re-meshed, " + std::to_string(rr.rounds) + " rounds"
                              : std::string("nothing to change")) +
                  "\n";
    surface = std::move(repaired.mesh);
  }
  if (o.gate != "none") {
    const auto checked = check::check_mesh(surface, {});
    const auto gate = check::apply_gate(checked, check::GateParams::for_profile(check::parse_profile(o.gate)));
    report["gate"] = check::to_json(gate);
    if (!gate.passed) {
      std::ostringstream msg;
      msg << "ctmesh tetra: " << o.input << " fails the " << o.gate << " gate:";
      for (const auto& v : gate.violations) msg << " " << v.rule << " (" << v.message << ");";
      emit_report(o.common, report, repair_line + check::format_report(checked, &gate));
      std::cerr << msg.str() << " nothing was written (see 'ctmesh check', or --gate none)\n";
      throw CLI::RuntimeError(kCheckFailed);
    }
  }

  auto result = tetmesh::tetrahedralize(surface, o.tet);
  report["tetgen"] = tetmesh::to_json(result.report);
  if (o.order == 2) report["second_order"] = tetmesh::to_json(tetmesh::make_second_order(result.mesh, {}));

  exporters::FeExportParams fe;
  fe.source_description = o.input;
  fe.material.youngs_modulus_mpa = o.youngs_mpa;
  fe.material.poisson_ratio = o.poisson;
  if (o.materials > 0) {
    const auto ct = io::read_volume(o.volume).volume;
    tetmesh::MaterialParams mp;
    mp.bins = o.materials;
    auto mat = tetmesh::assign_hu_materials(result.mesh, ct, mp);
    report["materials"] = tetmesh::to_json(mat.report);
    fe.bins = std::move(mat.bins);
  }
  for (const auto& out : o.outputs) exporters::write_tet_mesh(result.mesh, out, fe);
  report["outputs"] = o.outputs;
  report["seconds"] = total.seconds();

  const auto& q = result.report.quality;
  std::ostringstream human;
  human << "tetra " << o.input << ": " << q.nodes << " nodes";
  if (o.order == 2) human << " (" << result.mesh.nodes.size() << " with the mid-edge nodes)";
  human << ", " << q.tets << (o.order == 2 ? " C3D10" : " C3D4") << " tetrahedra, " << result.report.regions << " region(s)\n"
        << "  radius-edge ratio min/mean/max " << q.radius_edge_min << " / " << q.radius_edge_mean << " / "
        << q.radius_edge_max << "\n  dihedral angle min/max " << q.dihedral_min_deg << " / " << q.dihedral_max_deg
        << " deg\n  volume: tets " << q.volume_sum_mm3 << " mm3, surface " << result.report.surface_volume_mm3
        << " mm3 (relative difference " << result.report.volume_relative_difference << ")\n"
        << "  non-positive tets " << q.nonpositive_tets << ", TetGen " << result.report.seconds << " s, total "
        << total.seconds() << " s\n";
  human << repair_line;
  for (const auto& out : o.outputs) human << "  wrote " << out << "\n";
  emit_report(o.common, report, human.str());
}

}  // namespace

void register_tetra(CLI::App& app) {
  auto opts = std::make_shared<TetraOptions>();
  auto* cmd = app.add_subcommand("tetra", "Tetrahedral volume mesh of a closed surface (TetGen) for FE solvers");
  cmd->add_option("SURFACE", opts->input, "Closed surface mesh (.stl, .ply, .obj, .off)")->required();
  cmd->add_option("-o,--output", opts->outputs, "Output file(s): .inp (Abaqus/CalculiX), .vtu (ParaView), .msh (Gmsh)")
      ->required();
  cmd->add_option("--quality", opts->tet.radius_edge_ratio, "Radius-edge ratio bound (TetGen -q), [1, 10]")
      ->capture_default_str();
  cmd->add_option("--min-dihedral-deg", opts->tet.min_dihedral_deg, "Minimum dihedral angle bound, [0, 30]; 0 = off")
      ->capture_default_str();
  cmd->add_option("--max-volume-mm3", opts->tet.max_volume_mm3, "Maximum tetrahedron volume in mm^3; 0 = unbounded")
      ->capture_default_str();
  cmd->add_flag("--no-preserve-surface", opts->no_preserve_surface,
                "Allow Steiner points on the surface (default: keep the surface triangulation exactly)");
  cmd->add_option("--order", opts->order, "Element order: 1 = C3D4, 2 = C3D10 with curved boundary edges")
      ->capture_default_str();
  cmd->add_option("--gate", opts->gate, "Gate run on the surface first: fem, print or none")
      ->check(CLI::IsMember({"fem", "print", "none"}))
      ->capture_default_str();
  cmd->add_flag("--repair", opts->repair,
                "Repair the surface first (ctmesh repair with its defaults, aimed at the --gate profile); the report "
                "says what changed");
  cmd->add_option("--volume", opts->volume, "CT volume (in HU) for HU-based materials");
  cmd->add_option("--materials", opts->materials, "Number of HU-based material bins (needs --volume); 0 = one material")
      ->capture_default_str();
  cmd->add_option("--youngs-mpa", opts->youngs_mpa, "Young's modulus of the single material in MPa (cortical bone)")
      ->capture_default_str();
  cmd->add_option("--poisson", opts->poisson, "Poisson ratio of the single material")->capture_default_str();
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_tetra(*opts); });
}

}  // namespace ctmesh::cli
