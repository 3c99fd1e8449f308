// `ctmesh report MESH [--reference MC_MESH] [--compare compare.json]... [--check check.json]...
// [--title T] -o report.html`: one self-contained HTML page (report/report.h, mesh_report()):
// curvature renders, radius-ratio histograms, the tables of the given JSON files (the --json
// outputs of `ctmesh compare` and `ctmesh check`, laid out generically) and a WebGL viewer of the
// mesh's GLB. Exit 0 ok, 2 bad input (unreadable mesh or JSON), 3 output not written.

#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "commands.h"
#include "core/errors.h"
#include "meshio/read_mesh.h"
#include "report/report.h"

namespace ctmesh::cli {

namespace {

struct ReportOptions {
  std::string input;
  std::string reference;
  std::vector<std::string> compare_files;
  std::vector<std::string> check_files;
  std::string title;
  std::string output;
  std::string glb;
  std::string images;
  std::vector<std::string> views = {"anterior", "left", "superior"};
  int size_px = 480;
  report::MeshReportParams params;
  CommonOptions common;
};

nlohmann::json read_json_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InvalidInput(path + ": cannot open the JSON file");
  try {
    return nlohmann::json::parse(f);
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(path + ": not valid JSON (" + e.what() + ")");
  }
}

std::string file_name(const std::string& path) { return std::filesystem::path(path).filename().string(); }

void run_report(ReportOptions& o) {
  apply_common_options(o.common);
  o.params.views = o.views;
  o.params.render_width_px = o.params.render_height_px = o.size_px;
  o.params.title = o.title.empty() ? "ctmesh report: " + file_name(o.input) : o.title;
  o.params.glb_path = o.glb;
  o.params.validate();

  std::vector<report::Table> tables;
  for (const auto& f : o.compare_files) tables.push_back({"Comparison (" + file_name(f) + ")", read_json_file(f)});
  for (const auto& f : o.check_files) tables.push_back({"Check (" + file_name(f) + ")", read_json_file(f)});

  const TriangleMesh mesh = meshio::read_mesh(o.input);
  TriangleMesh reference;
  if (!o.reference.empty()) reference = meshio::read_mesh(o.reference);
  const report::MeshReportResult r =
      report::mesh_report({file_name(o.input), &mesh}, {file_name(o.reference), o.reference.empty() ? nullptr : &reference},
                          tables, o.params);
  report::write_report(r.html, o.output);

  nlohmann::json j = r.log;
  j["input"] = o.input;
  if (!o.reference.empty()) j["reference"] = o.reference;
  j["output"] = o.output;
  if (!o.glb.empty()) j["glb_output"] = o.glb;
  if (!o.images.empty()) {
    nlohmann::json files = nlohmann::json::array();
    for (const auto& f : report::write_images(r, o.images)) files.push_back(f.string());
    j["images"] = files;
  }
  std::ostringstream human;
  human << o.output << ": " << r.html.size() / 1024 << " KiB, " << j["page"]["pictures"].get<std::size_t>()
        << " renders, " << j["page"]["figures"].get<std::size_t>() << " histograms, "
        << j["page"]["tables"].get<std::size_t>() << " tables, 3D viewer of " << mesh.triangles.size()
        << " triangles\n";
  emit_report(o.common, j, human.str());
}

}  // namespace

void register_report(CLI::App& app) {
  auto opts = std::make_shared<ReportOptions>();
  auto* cmd = app.add_subcommand("report", "Write one self-contained HTML page: curvature renders, radius-ratio "
                                           "histograms, tables from compare/check JSON, and a 3D viewer");
  cmd->add_option("mesh", opts->input, "Triangle mesh: .stl, .ply, .obj or .off")->required();
  cmd->add_option("--reference", opts->reference, "Reference mesh (e.g. the marching-cubes mesh), rendered alongside");
  cmd->add_option("--compare", opts->compare_files, "Output of 'ctmesh compare --json' (repeatable), shown as a table");
  cmd->add_option("--check", opts->check_files, "Output of 'ctmesh check --json' (repeatable), shown as a table");
  cmd->add_option("--title", opts->title, "Page title (default 'ctmesh report: MESH')");
  cmd->add_option("-o,--output", opts->output, "The HTML file to write")->required();
  cmd->add_option("--glb", opts->glb, "Also keep the viewer's GLB (curvature colours as COLOR_0) at this path");
  cmd->add_option("--images", opts->images, "Also write every render as PNG and every histogram as SVG into this folder");
  cmd->add_option("--views", opts->views,
                  "Render views, comma separated: anterior, posterior, left (lateral), right, superior, inferior "
                  "(default anterior,left,superior)")
      ->delimiter(',');
  cmd->add_option("--size", opts->size_px, "Render width and height in pixels, 16..4096 (default 480)");
  cmd->add_option("--bins", opts->params.histogram_bins, "Radius-ratio histogram bins, 1..1000 (default 10)");
  cmd->add_option("--clamp", opts->params.curvature_clamp_percentile,
                  "Fraction of vertices clipped at each end of the curvature colour range, [0, 0.5) (default 0.02)");
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_report(*opts); });
}

}  // namespace ctmesh::cli
