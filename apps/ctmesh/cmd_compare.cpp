// `ctmesh compare MESH... --reference REF [--truth PHANTOM.json] [--json|--csv|--markdown]`:
// measures, Hausdorff distances to a reference and distances to a phantom's analytic truth
// (src/compare, ALGORITHMS §12), printed as the paper's tables; with --terrace-volume the
// terrace index of every mesh on that volume's slices (issue #25).

#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>

#include "commands.h"
#include "compare/compare.h"
#include "core/atomic_file.h"
#include "core/errors.h"
#include "io/read_volume.h"
#include "meshio/read_mesh.h"
#include "phantom/phantom.h"

namespace ctmesh::cli {
namespace {

struct CompareOptions {
  std::vector<std::string> meshes;
  std::string reference;
  std::string truth;
  std::string names;
  std::string terrace_volume;
  std::string output;
  bool csv = false;
  bool markdown = false;
  bool no_symmetric = false;
  compare::CompareParams params;
  CommonOptions common;
};

std::vector<std::string> split_names(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream s(text);
  std::string part;
  while (std::getline(s, part, ',')) out.push_back(part);
  return out;
}

phantom::Shape read_truth(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InvalidInput(path + ": cannot open the truth file");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const std::exception& e) {
    throw InvalidInput(path + ": not a JSON truth file (" + e.what() + ")");
  }
  try {
    return phantom::shape_from_json(j);
  } catch (const InvalidInput& e) {
    throw InvalidInput(path + ": " + e.what());
  }
}

void run_compare(CompareOptions o) {
  apply_common_options(o.common);
  if (o.csv && o.markdown) throw InvalidParameter("--csv and --markdown: choose one output format");
  if (o.reference.empty() && o.truth.empty() && o.terrace_volume.empty())
    throw InvalidParameter("give --reference REF, --truth PHANTOM.json, --terrace-volume VOLUME, or several");
  o.params.symmetric = !o.no_symmetric;
  o.params.validate();
  std::vector<std::string> names = split_names(o.names);
  if (!o.names.empty() && names.size() != o.meshes.size())
    throw InvalidParameter("--names: " + std::to_string(names.size()) + " names for " + std::to_string(o.meshes.size()) +
                           " meshes");
  if (o.names.empty())
    for (const auto& m : o.meshes) names.push_back(std::filesystem::path(m).stem().string());

  // Read everything before the (long) measurement, so a bad file fails fast.
  std::optional<phantom::Shape> truth;
  if (!o.truth.empty()) truth = read_truth(o.truth);
  TriangleMesh reference;
  if (!o.reference.empty()) reference = meshio::read_mesh(o.reference);
  std::optional<Grid> terrace_grid;
  if (!o.terrace_volume.empty()) terrace_grid = io::read_volume(o.terrace_volume).volume.grid;
  std::vector<TriangleMesh> meshes;
  meshes.reserve(o.meshes.size());
  for (const auto& m : o.meshes) meshes.push_back(meshio::read_mesh(m));

  std::vector<compare::NamedMesh> named;
  for (std::size_t k = 0; k < meshes.size(); ++k) named.push_back({names[k], &meshes[k]});
  compare::NamedMesh ref{std::filesystem::path(o.reference).stem().string(), &reference};
  compare::CompareReport r;
  const bool distances = !o.reference.empty() || truth;
  if (distances) {
    try {
      r = compare::compare_meshes(named, o.reference.empty() ? nullptr : &ref, truth ? &*truth : nullptr, o.params);
    } catch (const InvalidInput& e) {
      throw InvalidInput((o.reference.empty() ? std::string("compare") : o.reference) + ": " + e.what());
    }
  }
  std::vector<std::pair<std::string, compare::TerraceStats>> terraces;
  if (terrace_grid) {
    if (!o.reference.empty()) terraces.emplace_back(ref.name, compare::terrace_index(reference, *terrace_grid));
    for (const auto& m : named) terraces.emplace_back(m.name, compare::terrace_index(*m.mesh, *terrace_grid));
  }

  nlohmann::json j = distances ? compare::to_json(r) : nlohmann::json::object();
  if (terrace_grid) {
    nlohmann::json t = nlohmann::json::array();
    for (const auto& [name, s] : terraces) {
      nlohmann::json row = compare::to_json(s);
      row["name"] = name;
      t.push_back(row);
    }
    j["terrace"] = t;
    j["terrace_volume_path"] = o.terrace_volume;
  }
  j["command"] = "compare";
  j["inputs"] = o.meshes;
  j["reference_path"] = o.reference;
  j["truth_path"] = o.truth;
  std::string table = distances ? (o.csv ? compare::format_csv(r) : compare::format_markdown(r)) : std::string();
  if (terrace_grid && !o.csv) table += (table.empty() ? "" : "\n") + compare::format_terrace_markdown(terraces);
  if (!o.output.empty()) {
    write_file_atomically(o.output, [&](const std::filesystem::path& tmp) {
      std::ofstream out(tmp);
      out << table;
      out.close();
      if (!out) throw IoError(o.output + ": cannot write the table");
    });
  }
  emit_report(o.common, j, table);
}

}  // namespace

void register_compare(CLI::App& app) {
  auto opts = std::make_shared<CompareOptions>();
  auto* cmd = app.add_subcommand(
      "compare",
      "Compare meshes with a reference mesh (Hausdorff max / mean / RMS, one-sided and symmetric) and with a "
      "phantom's analytic truth; measures and radius-ratio statistics; the paper's tables (ALGORITHMS 12)");
  cmd->add_option("meshes", opts->meshes, "Meshes to evaluate (.stl, .ply, .obj, .off)")->required();
  cmd->add_option("--reference", opts->reference, "Reference mesh, e.g. the marching-cubes surface (same frame, mm)");
  cmd->add_option("--truth", opts->truth, "Phantom truth JSON written by 'ctmesh phantom' (LPS mm)");
  cmd->add_option("--terrace-volume", opts->terrace_volume,
                  "Also print each mesh's terrace index on this volume's slices (mean |H| at slice centres or "
                  "half-way over mean |H| at 0.2-0.3 step; 1 = no terraces; issue #25)");
  cmd->add_option("--names", opts->names, "Comma-separated row labels, one per mesh (default: file stems)");
  cmd->add_flag("--csv", opts->csv, "Print CSV (one row per mesh) instead of the Markdown tables");
  cmd->add_flag("--markdown", opts->markdown, "Print the Markdown tables (the default human output)");
  cmd->add_option("-o,--output", opts->output, "Also write the tables (Markdown, or CSV with --csv) to this file");
  cmd->add_option("--samples-per-mm2", opts->params.samples_per_mm2,
                  "Area-uniform samples per mm^2 (stratified per triangle), > 0; vertices are added")
      ->capture_default_str();
  cmd->add_option("--seed", opts->params.seed, "Seed of the area samples")->capture_default_str();
  cmd->add_flag("--no-symmetric", opts->no_symmetric, "Skip reference -> mesh (and the symmetric Hausdorff distance)");
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_compare(*opts); });
}

}  // namespace ctmesh::cli
