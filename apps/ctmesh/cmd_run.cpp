// `ctmesh run INPUT --out DIR`: the whole job in one command, for one series or a batch.
//   read -> reconstruct -> print + fem gates -> STL + 3MF + GLB -> TetGen -> INP + VTU
//   -> marching-cubes reference + compare -> report.html
// Every step calls the same library function as its own command (reconstruct, check,
// export, tetra, mc, compare, report), so `run` and the single commands cannot drift apart.
// With --batch LIST (a text file with one input per line, or a folder whose entries are
// the series) each case runs in DIR/<case>/, a failed case is recorded and the batch goes on;
// DIR/batch_summary.{json,csv} list every case's status and reason; the exit code is 0 only
// when every case succeeded (else the largest case exit code).

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>

#include <unistd.h>

#include <nlohmann/json.hpp>

#include "check/check_mesh.h"
#include "commands.h"
#include "compare/compare.h"
#include "core/atomic_file.h"
#include "core/errors.h"
#include "core/memory.h"
#include "core/progress.h"
#include "core/timer.h"
#include "exporters/export.h"
#include "exporters/export_tets.h"
#include "io/read_volume.h"
#include "mc/marching_cubes.h"
#include "pipeline/reconstruct.h"
#include "reconstruct_options.h"
#include "report/report.h"
#include "tetmesh/second_order.h"
#include "tetmesh/tetrahedralize.h"

namespace ctmesh::cli {
namespace {

namespace fs = std::filesystem;

struct RunOptions {
  std::string input;
  std::string out_dir;
  std::string batch;
  ReconstructCliOptions recon;
  int order = 2;
  bool no_tetra = false;
  double max_volume_mm3 = 0.0;
  CommonOptions common;
};

/// Outcome of one case (one series).
struct CaseResult {
  std::string name;
  std::string input;
  std::string out_dir;
  int exit_code = kOk;
  std::string status = "ok";  // ok | gate_failed | bad_input | output_failed | internal
  std::string reason;
  double seconds = 0.0;
  std::size_t triangles = 0;
  std::size_t tets = 0;
  std::vector<std::string> outputs;
  std::string figures;  // one line of key figures for the summary
  nlohmann::json report;
};

const char* status_of(int code) {
  switch (code) {
    case kOk: return "ok";
    case kCheckFailed: return "gate_failed";
    case kBadInput: return "bad_input";
    case kOutputFailed: return "output_failed";
    default: return "internal";
  }
}

/// A file or folder name usable as a case / output stem.
std::string stem_of(const std::string& input) {
  fs::path p(input);
  while (!p.empty() && p.filename().empty()) p = p.parent_path();  // "dir/" -> "dir"
  std::string name = p.filename().string();
  const std::string ext = lower_extension(p);
  std::error_code ec;
  if (!ext.empty() && !fs::is_directory(p, ec) && name.size() > ext.size()) name.resize(name.size() - ext.size());
  for (char& c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.')) c = '_';
  return name.empty() ? std::string("case") : name;
}

std::string format_bytes(std::uintmax_t n) {
  char buf[64];
  if (n >= 1048576) std::snprintf(buf, sizeof buf, "%.1f MiB", static_cast<double>(n) / 1048576.0);
  else std::snprintf(buf, sizeof buf, "%.1f KiB", static_cast<double>(n) / 1024.0);
  return buf;
}

void write_text(const fs::path& path, const std::string& text) {
  write_file_atomically(path, [&](const fs::path& tmp) {
    std::ofstream f(tmp);
    f << text;
    if (!f) throw IoError(path.string() + ": cannot write");
  });
}

/// Runs one series into `dir`. Never throws for problems of the case itself: they end up in
/// the result (status, exit code, one-line reason), so that a batch can go on.
CaseResult run_case(const RunOptions& o, const std::string& input, const fs::path& dir) {
  CaseResult c;
  c.name = stem_of(input);
  c.input = input;
  c.out_dir = dir.string();
  const Stopwatch clock;
  nlohmann::json& j = c.report;
  j["input"] = input;
  j["out_dir"] = dir.string();
  const int steps = o.no_tetra ? 6 : 8;
  int step = 0;
  const auto begin_step = [&](const char* what) {
    ++step;
    char prefix[64];
    std::snprintf(prefix, sizeof prefix, "[%d/%d %s] ", step, steps, what);
    set_progress_prefix(prefix);
    if (progress_enabled()) std::fprintf(stderr, "%s\n", prefix);
  };
  try {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (!fs::is_directory(dir))
      throw IoError(dir.string() + ": cannot create the output folder" + (ec ? ": " + ec.message() : std::string()));
    if (::access(dir.c_str(), W_OK) != 0)
      throw IoError(dir.string() + ": cannot write into the output folder: " + std::strerror(errno));

    begin_step("read");
    const io::ReadVolumeParams rp = to_read_params(o.recon);
    const io::ReadVolumeResult in = io::read_volume(input, rp);
    j["read"] = io::to_json(in.report);

    begin_step("reconstruct");
    const pipeline::ReconstructParams p = to_params(o.recon);
    const pipeline::ReconstructResult r = pipeline::run_reconstruction(in.volume, p);
    j["reconstruct"] = pipeline::to_json(r.report);
    c.triangles = r.mesh.triangles.size();
    {
      std::vector<std::string> warnings;
      for (const auto* list : {&in.report.warnings, &r.report.warnings})
        for (const std::string& w : *list) warnings.push_back(input + ": " + w);
      print_warnings(o.common, "run", warnings);
    }

    begin_step("gate");
    const check::GateResult print_gate =
        check::apply_gate(r.report.check, check::GateParams::for_profile(check::Profile::kPrint));
    const check::GateResult fem_gate =
        check::apply_gate(r.report.check, check::GateParams::for_profile(check::Profile::kFem));
    j["gate_print"] = check::to_json(print_gate);
    j["gate_fem"] = check::to_json(fem_gate);
    if (!print_gate.passed) {
      c.exit_code = kCheckFailed;
      c.reason = "the reconstruction fails the print gate: " +
                 (print_gate.violations.empty() ? std::string("?") : print_gate.violations.front().rule + " (" +
                                                                         print_gate.violations.front().message + ")");
      throw CLI::RuntimeError(kCheckFailed);
    }

    begin_step("export");
    exporters::ExportParams ep;
    ep.source_description = "ctmesh run " + input;
    ep.title = c.name;
    {
      const Grid& g = in.volume.grid;
      std::ostringstream sp;
      sp << g.spacing_x_mm << " x " << g.spacing_y_mm << " x " << g.mean_slice_step_mm() << " mm";
      ep.voxel_spacing = sp.str();
    }
    // The gated writer of `ctmesh export`: print gate again on what is written, and the float32
    // re-check of STL, 3MF and glTF (rounding must not break the mesh).
    j["exports"] = nlohmann::json::array();
    for (const char* ext : {".stl", ".3mf", ".glb"}) {
      const fs::path out = dir / (c.name + ext);
      exporters::ExportReport er;
      try {
        exporters::export_mesh(r.mesh, out, ep, &er);
      } catch (...) {
        j["exports"].push_back(exporters::to_json(er));
        throw;
      }
      j["exports"].push_back(exporters::to_json(er));
      c.outputs.push_back(out.string());
    }

    if (!o.no_tetra) {
      begin_step("tetra");
      if (!fem_gate.passed) {
        c.exit_code = kCheckFailed;
        c.reason = "the surface fails the fem gate, no tetrahedra: " +
                   (fem_gate.violations.empty() ? std::string("?") : fem_gate.violations.front().rule + " (" +
                                                                       fem_gate.violations.front().message + ")");
        throw CLI::RuntimeError(kCheckFailed);
      }
      tetmesh::TetParams tp;
      tp.max_volume_mm3 = o.max_volume_mm3;
      tp.validate();
      auto tets = tetmesh::tetrahedralize(r.mesh, tp);
      j["tetgen"] = tetmesh::to_json(tets.report);
      if (o.order == 2) j["second_order"] = tetmesh::to_json(tetmesh::make_second_order(tets.mesh, {}));
      c.tets = tets.mesh.tets.size();

      begin_step("fe export");
      exporters::FeExportParams fe;
      fe.source_description = "ctmesh run " + input;
      for (const char* ext : {".inp", ".vtu"}) {
        const fs::path out = dir / (c.name + ext);
        exporters::write_tet_mesh(tets.mesh, out, fe);
        c.outputs.push_back(out.string());
      }
    }

    begin_step("compare");
    // The marching-cubes reference of the same selected bone, on the grey values (ALGORITHMS
    // §11.1): what the reconstruction is measured against, as in the paper's Table 2.
    mc::McParams mp;
    mp.threshold = o.recon.threshold_hu;
    const mc::McResult mc_grid = mc::marching_cubes_within(in.volume, r.mask, 2, mp);
    const TriangleMesh mc_mesh = to_patient_frame(mc_grid.mesh, in.volume.grid);
    j["mc_reference"] = mc::to_json(mc_grid.report);
    {
      exporters::ExportParams mcp = ep;
      mcp.source_description = "ctmesh run " + input + ": marching-cubes reference";
      mcp.title = c.name + "_mc";
      const fs::path out = dir / (c.name + "_mc.stl");
      exporters::write_mesh(mc_mesh, out, mcp);
      c.outputs.push_back(out.string());
    }
    const compare::NamedMesh ours{"ctmesh", &r.mesh};
    const compare::NamedMesh reference{"marching cubes", &mc_mesh};
    const compare::CompareReport cmp = compare::compare_meshes({ours}, &reference, nullptr, {});
    const nlohmann::json cmp_json = compare::to_json(cmp);
    j["compare"] = cmp_json;
    write_text(dir / "compare.json", cmp_json.dump(2) + "\n");
    write_text(dir / "compare.md", compare::format_markdown(cmp));
    c.outputs.push_back((dir / "compare.json").string());
    for (const auto& row : cmp.rows)
      if (!row.is_reference && row.to_reference) {
        char line[200];
        std::snprintf(line, sizeof line,
                      "distance to marching cubes mean %.3f / RMS %.3f / max %.3f mm, volume %+.2f %%; genus %d (carrier %d)",
                      row.to_reference->mean_mm, row.to_reference->rms_mm, row.to_reference->max_mm,
                      100.0 * (row.summary.volume_mm3 / cmp.rows.front().summary.volume_mm3 - 1.0), r.report.genus,
                      r.report.carrier_genus);
        c.figures = line;
      }
    c.outputs.push_back((dir / "compare.md").string());

    begin_step("report");
    report::MeshReportParams rp2;
    rp2.title = "ctmesh run: " + c.name;
    const nlohmann::json check_json{{"check", check::to_json(r.report.check)},
                                    {"gate_print", check::to_json(print_gate)},
                                    {"gate_fem", check::to_json(fem_gate)}};
    const report::MeshReportResult page =
        report::mesh_report({c.name + " (ctmesh)", &r.mesh}, {c.name + " (marching cubes)", &mc_mesh},
                            {{"Comparison with marching cubes", cmp_json}, {"Quality gate", check_json}}, rp2);
    report::write_report(page.html, dir / "report.html");
    c.outputs.push_back((dir / "report.html").string());
  } catch (const CLI::RuntimeError& e) {
    c.exit_code = e.get_exit_code();
  } catch (...) {
    c.exit_code = exit_code_of_current_exception(c.reason);
  }
  set_progress_prefix("");
  c.status = status_of(c.exit_code);
  c.seconds = clock.seconds();
  j["status"] = c.status;
  j["exit_code"] = c.exit_code;
  if (!c.reason.empty()) j["reason"] = c.reason;
  j["outputs"] = c.outputs;
  j["seconds"] = c.seconds;
  // The case's own report, also for a failed case (it says where it stopped).
  try {
    if (fs::is_directory(dir)) {
      const fs::path rp = dir / "run.json";
      write_file_atomically(rp, [&](const fs::path& tmp) {
        std::ofstream f(tmp);
        f << j.dump(2) << "\n";
        if (!f) throw IoError(rp.string() + ": cannot write the run report");
      });
    }
  } catch (const IoError& e) {
    if (c.exit_code == kOk) {
      c.exit_code = kOutputFailed;
      c.status = status_of(c.exit_code);
      c.reason = e.what();
    }
  }
  return c;
}

std::string human_summary(const CaseResult& c) {
  std::ostringstream h;
  h << c.input << " -> " << c.out_dir << ": " << c.status;
  if (!c.reason.empty()) h << " (" << c.reason << ")";
  h << ", " << c.triangles << " triangles";
  if (c.tets) h << ", " << c.tets << " tetrahedra";
  char t[32];
  std::snprintf(t, sizeof t, ", %.1f s\n", c.seconds);
  h << t;
  if (!c.figures.empty()) h << "  " << c.figures << "\n";
  for (const auto& out : c.outputs) {
    std::error_code ec;
    const auto size = fs::file_size(out, ec);
    h << "  " << out << (ec ? std::string() : "  (" + format_bytes(size) + ")") << "\n";
  }
  return h.str();
}

/// The cases of --batch: lines of a list file (blank lines and '#' comments skipped), or
/// the entries of a folder (sorted), each a volume file or a series folder.
std::vector<std::string> batch_inputs(const std::string& batch) {
  std::vector<std::string> inputs;
  std::error_code ec;
  if (fs::is_directory(batch, ec)) {
    for (const auto& e : fs::directory_iterator(batch, ec))
      if (e.path().filename().string().rfind('.', 0) != 0) inputs.push_back(e.path().string());
    std::sort(inputs.begin(), inputs.end());
  } else {
    std::ifstream f(batch);
    if (!f) throw InvalidInput(batch + ": cannot read the batch list (a text file with one input per line, or a folder)");
    std::string line;
    while (std::getline(f, line)) {
      const auto b = line.find_first_not_of(" \t\r");
      if (b == std::string::npos || line[b] == '#') continue;
      const auto e = line.find_last_not_of(" \t\r");
      inputs.push_back(line.substr(b, e - b + 1));
    }
  }
  if (inputs.empty()) throw InvalidInput(batch + ": the batch has no inputs");
  return inputs;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char ch : s) q += ch == '"' ? std::string("\"\"") : std::string(1, ch);
  return q + "\"";
}

void run_batch(const RunOptions& o) {
  const std::vector<std::string> inputs = batch_inputs(o.batch);
  const fs::path out(o.out_dir);
  std::error_code ec;
  fs::create_directories(out, ec);
  if (!fs::is_directory(out)) throw IoError(o.out_dir + ": cannot create the output folder");
  std::set<std::string> used;
  nlohmann::json cases = nlohmann::json::array();
  std::ostringstream csv;
  csv << "case,input,status,exit_code,seconds,triangles,tetrahedra,reason\n";
  int worst = kOk, failed = 0;
  std::string human;
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    std::string name = stem_of(inputs[i]);
    for (int k = 2; used.count(name); ++k) name = stem_of(inputs[i]) + "_" + std::to_string(k);
    used.insert(name);
    if (progress_enabled()) std::fprintf(stderr, "case %zu/%zu: %s\n", i + 1, inputs.size(), inputs[i].c_str());
    CaseResult c = run_case(o, inputs[i], out / name);
    c.name = name;
    if (c.exit_code != kOk) ++failed;
    worst = std::max(worst, c.exit_code);
    nlohmann::json e{{"case", name},        {"input", c.input},         {"status", c.status},
                     {"exit_code", c.exit_code}, {"seconds", c.seconds}, {"triangles", c.triangles},
                     {"tetrahedra", c.tets},  {"reason", c.reason},       {"outputs", c.outputs}};
    cases.push_back(e);
    char secs[32];
    std::snprintf(secs, sizeof secs, "%.2f", c.seconds);
    csv << csv_field(name) << "," << csv_field(c.input) << "," << c.status << "," << c.exit_code << "," << secs << ","
        << c.triangles << "," << c.tets << "," << csv_field(c.reason) << "\n";
    human += human_summary(c);
  }
  nlohmann::json summary{{"batch", o.batch}, {"out_dir", o.out_dir}, {"cases", cases},
                         {"failed", failed}, {"succeeded", static_cast<int>(inputs.size()) - failed}};
  write_text(out / "batch_summary.json", summary.dump(2) + "\n");
  write_text(out / "batch_summary.csv", csv.str());
  char line[160];
  std::snprintf(line, sizeof line, "batch: %zu cases, %d succeeded, %d failed; summary in %s\n", inputs.size(),
                static_cast<int>(inputs.size()) - failed, failed, (out / "batch_summary.{json,csv}").string().c_str());
  human += line;
  emit_report(o.common, summary, human);
  if (worst != kOk) throw CLI::RuntimeError(worst);
}

void run_run(const RunOptions& o) {
  apply_common_options(o.common);
  if (o.order != 1 && o.order != 2) throw InvalidParameter("--order must be 1 or 2");
  if (o.input.empty() == o.batch.empty()) throw InvalidParameter("give either INPUT or --batch LIST, not both");
  if (!o.batch.empty()) return run_batch(o);

  // A missing input is refused before the output folder or a run.json is made (a glob of
  // slices is left to the reader).
  std::error_code ec;
  if (o.input.find_first_of("*?[") == std::string::npos && !fs::exists(o.input, ec))
    throw InvalidInput(o.input + ": not found");
  const CaseResult c = run_case(o, o.input, fs::path(o.out_dir));
  emit_report(o.common, c.report, human_summary(c));
  if (c.exit_code != kOk) {
    std::fprintf(stderr, "ctmesh run: %s: %s\n", o.input.c_str(), c.reason.c_str());
    throw CLI::RuntimeError(c.exit_code);
  }
}

}  // namespace

void register_run(CLI::App& app) {
  auto opts = std::make_shared<RunOptions>();
  auto* cmd = app.add_subcommand(
      "run", "The whole job: CT volume -> gated STL, 3MF and GLB -> TetGen -> INP and VTU (one series or --batch)");
  cmd->add_option("input", opts->input,
                  "Volume: .nrrd/.nhdr, .mha/.mhd, .nii/.nii.gz, a DICOM folder, or a folder/glob of PNG/TIFF slices");
  cmd->add_option("--out", opts->out_dir, "Output folder (created if missing)")->required();
  cmd->add_option("--batch", opts->batch,
                  "Run every series of LIST (a text file, one input per line, or a folder) into OUT/<case>/");
  add_reconstruct_options(*cmd, opts->recon);
  cmd->add_option("--order", opts->order, "Tetrahedra: 1 = C3D4, 2 = C3D10 (default 2)");
  cmd->add_option("--max-volume-mm3", opts->max_volume_mm3, "Maximum tetrahedron volume in mm^3; 0 = unbounded");
  cmd->add_flag("--no-tetra", opts->no_tetra, "Stop after the surface exports");
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_run(*opts); });
}

}  // namespace ctmesh::cli
