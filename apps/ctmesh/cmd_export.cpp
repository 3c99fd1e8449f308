// `ctmesh export MESH -o OUT.{stl,3mf,glb,gltf,ply,obj,off} [--gate print|fem|none] [--ascii]
// [--recenter] [--color curvature|quality]`: writes a triangle mesh for printing or viewing
// through exporters::export_mesh(): the quality gate and the float32 check run first, and a mesh
// that fails either is not written (exit 1, the report names the rule). Coordinates stay in the
// scanner (LPS) frame in mm unless --recenter.

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string>

#include "commands.h"
#include "core/errors.h"
#include "curvature/curvature.h"
#include "exporters/export.h"
#include "meshio/read_mesh.h"

namespace ctmesh::cli {
namespace {

struct ExportOptions {
  std::string input;
  std::string output;
  std::string gate = "print";
  bool ascii = false;
  bool recenter = false;
  std::string color;  // "", "curvature" or "quality"
  std::string title;
  std::string voxel_spacing;
  CommonOptions common;
};

void run_export(const ExportOptions& o) {
  apply_common_options(o.common);
  const std::filesystem::path out(o.output);
  require_mesh_output(o.output);
  const std::string ext = lower_extension(out);
  if (!o.color.empty() && ext != ".glb" && ext != ".gltf" && ext != ".ply" && ext != ".obj")
    throw InvalidParameter("--color " + o.color + ": " + ext + " has no vertex colours (use .glb, .gltf, .ply or .obj)");

  exporters::ExportParams ep;
  ep.gate = exporters::parse_gate_profile(o.gate);
  ep.ascii = o.ascii;
  ep.recenter = o.recenter;
  ep.source_description = "ctmesh export " + std::filesystem::path(o.input).filename().string() + ", LPS";
  ep.title = o.title.empty() ? out.stem().string() : o.title;
  ep.voxel_spacing = o.voxel_spacing;

  const TriangleMesh mesh = meshio::read_mesh(o.input);

  nlohmann::json j;
  j["command"] = "export";
  j["input"] = o.input;
  j["output"] = o.output;
  std::ostringstream h;
  h << "export: " << o.input << " -> " << o.output << "\n";
  if (o.color == "curvature") {
    const curvature::CurvatureResult c = curvature::mean_curvature(mesh);
    ep.vertex_colors = curvature::colour_map(c.mean_curvature_per_mm, c.report.lo_per_mm, c.report.hi_per_mm,
                                             curvature::ColourMap::diverging);
    j["color"] = {{"field", "mean_curvature"}, {"map", "diverging"}, {"curvature", curvature::to_json(c.report)}};
    h << "  colour    mean curvature, blue-white-red over +-" << std::max(std::abs(c.report.lo_per_mm), std::abs(c.report.hi_per_mm))
      << " 1/mm (2nd..98th percentile " << c.report.lo_per_mm << " .. " << c.report.hi_per_mm << ", mean "
      << c.report.mean_per_mm << " 1/mm)\n";
  } else if (o.color == "quality") {
    ep.vertex_colors =
        curvature::colour_map(curvature::vertex_radius_ratio(mesh), 0.0, 1.0, curvature::ColourMap::sequential);
    j["color"] = {{"field", "vertex_radius_ratio"}, {"map", "sequential"}, {"lo", 0.0}, {"hi", 1.0}};
    h << "  colour    radius-ratio quality (mean of incident faces), viridis over [0, 1]\n";
  }

  exporters::ExportReport rep;
  try {
    exporters::export_mesh(mesh, out, ep, &rep);
  } catch (const GateFailed&) {
    j["export"] = exporters::to_json(rep);
    // The one-line reason goes to stderr from main(); the report shows every failed rule.
    emit_report(o.common, j, h.str() + exporters::format_report(rep));
    throw;
  }
  j["export"] = exporters::to_json(rep);
  emit_report(o.common, j, h.str() + exporters::format_report(rep));
}

}  // namespace

void register_export(CLI::App& app) {
  auto opts = std::make_shared<ExportOptions>();
  auto* cmd = app.add_subcommand(
      "export", "Write a triangle mesh for printing or viewing (STL, 3MF, glTF/GLB, PLY, OBJ, OFF) after the quality "
                "gate and a float32 check; a failing mesh is not written (exit 1)");
  cmd->add_option("mesh", opts->input, "Triangle mesh: .stl, .ply, .obj or .off (mm)")->required();
  cmd->add_option("-o,--output", opts->output,
                  "Output: .stl (binary; --ascii), .3mf (mm), .glb/.gltf (metres, +Y up), .ply, .obj, .off")
      ->required();
  cmd->add_option("--gate", opts->gate,
                  "Gate before writing: print (default: closed, manifold, outward, no self-intersections, no "
                  "degenerate faces or tiny shells), fem (print + element-quality thresholds) or none")
      ->check(CLI::IsMember({"print", "fem", "none"}));
  cmd->add_flag("--ascii", opts->ascii, "Text STL / PLY instead of binary");
  cmd->add_flag("--recenter", opts->recenter,
                "Translate the bounding-box centre to the origin (the offset is reported); default: scanner frame, mm");
  cmd->add_option("--color", opts->color,
                  "Per-vertex colours (.glb/.gltf COLOR_0, .ply, .obj): curvature (mean curvature, blue-white-red) or "
                  "quality (radius ratio, viridis)")
      ->check(CLI::IsMember({"curvature", "quality"}));
  cmd->add_option("--title", opts->title, "Title (3MF metadata, glTF node name); default: the output's file stem");
  cmd->add_option("--voxel-spacing", opts->voxel_spacing, "Free text for the 3MF ctmesh:VoxelSpacing metadata");
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_export(*opts); });
}

}  // namespace ctmesh::cli
