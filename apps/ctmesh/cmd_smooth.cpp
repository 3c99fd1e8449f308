// `ctmesh smooth MESH --method laplacian|taubin|hc|bilateral --iterations N -o OUT`: the
// baseline smoothers of src/smooth (ALGORITHMS §11.2–11.5), for comparisons with `ctmesh compare`.

#include <iomanip>
#include <memory>
#include <sstream>

#include "commands.h"
#include "core/errors.h"
#include "exporters/export.h"
#include "meshio/read_mesh.h"
#include "smooth/smooth.h"

namespace ctmesh::cli {
namespace {

struct SmoothOptions {
  std::string input;
  std::string output;
  std::string method = "laplacian";
  std::string weights = "uniform";
  smooth::SmoothParams params;
  bool ascii = false;
  CommonOptions common;
};

std::string fmt(double v, int prec = 6) {
  std::ostringstream s;
  s << std::setprecision(prec) << v;
  return s.str();
}

void run_smooth(SmoothOptions o) {
  apply_common_options(o.common);
  require_mesh_output(o.output);
  o.params.method = smooth::parse_method(o.method);
  o.params.weights = smooth::parse_weights(o.weights);
  o.params.validate();
  const TriangleMesh in = meshio::read_mesh(o.input);
  smooth::SmoothResult r;
  try {
    r = smooth::smooth_mesh(in, o.params);
  } catch (const InvalidInput& e) {
    throw InvalidInput(o.input + ": " + e.what());
  }
  exporters::ExportParams ep;
  ep.ascii = o.ascii;
  ep.source_description = "ctmesh smooth " + std::filesystem::path(o.input).filename().string() + " --method " + o.method +
                          " --iterations " + std::to_string(o.params.iterations);
  ep.title = std::filesystem::path(o.output).stem().string();
  exporters::write_mesh(r.mesh, o.output, ep);

  nlohmann::json j;
  j["command"] = "smooth";
  j["input"] = o.input;
  j["output"] = o.output;
  j["params"] = smooth::to_json(o.params);
  j["smooth"] = smooth::to_json(r.report);
  const auto& rep = r.report;
  std::ostringstream h;
  h << "smooth: " << o.input << " -> " << o.output << "\n"
    << "  " << smooth::to_string(rep.method) << ", " << rep.iterations << " iterations";
  if (rep.method == smooth::Method::bilateral)
    h << ", sigma_c " << fmt(rep.sigma_c_mm, 4) << " mm, sigma_s " << fmt(rep.sigma_s_mm, 4) << " mm, mean neighbourhood "
      << fmt(rep.mean_neighbourhood, 4);
  else
    h << ", " << smooth::to_string(rep.weights) << " weights";
  h << "\n  area " << fmt(rep.area_before_mm2) << " -> " << fmt(rep.area_after_mm2) << " mm2 ("
    << fmt(100.0 * rep.area_change(), 4) << " %)\n"
    << "  volume " << fmt(rep.volume_before_mm3) << " -> " << fmt(rep.volume_after_mm3) << " mm3 ("
    << fmt(100.0 * rep.volume_change(), 4) << " %)\n"
    << "  displacement max " << fmt(rep.max_displacement_mm, 4) << " mm, mean " << fmt(rep.mean_displacement_mm, 4)
    << " mm, " << fmt(rep.seconds, 3) << " s\n";
  emit_report(o.common, j, h.str());
}

}  // namespace

void register_smooth(CLI::App& app) {
  auto opts = std::make_shared<SmoothOptions>();
  auto* cmd = app.add_subcommand(
      "smooth",
      "Baseline mesh smoothing for comparisons: Laplacian, Taubin lambda|mu, HC-Laplacian, Fleishman bilateral "
      "(ALGORITHMS 11); vertices move, connectivity is kept, no volume rescaling");
  cmd->add_option("input", opts->input, "Input mesh (.stl, .ply, .obj, .off)")->required();
  cmd->add_option("-o,--output", opts->output, "Output mesh; format by extension (.stl, .ply, .obj, .off, .3mf, .glb, .gltf)")
      ->required();
  cmd->add_option("--method", opts->method, "laplacian | taubin | hc | bilateral")
      ->capture_default_str()
      ->check(CLI::IsMember({"laplacian", "taubin", "hc", "bilateral"}));
  cmd->add_option("--iterations", opts->params.iterations,
                  "Iterations, >= 0 (Taubin: one iteration = lambda step + mu step)")
      ->capture_default_str();
  cmd->add_option("--weights", opts->weights, "Umbrella weights of laplacian / taubin / hc: uniform | cotangent")
      ->capture_default_str()
      ->check(CLI::IsMember({"uniform", "cotangent"}));
  cmd->add_option("--lambda", opts->params.lambda, "Laplacian step, (0, 1]")->capture_default_str();
  cmd->add_option("--taubin-lambda", opts->params.taubin_lambda, "Taubin shrinking step, > 0")->capture_default_str();
  cmd->add_option("--taubin-mu", opts->params.taubin_mu, "Taubin inflating step, < -lambda")->capture_default_str();
  cmd->add_option("--hc-alpha", opts->params.hc_alpha, "HC alpha, [0, 1]")->capture_default_str();
  cmd->add_option("--hc-beta", opts->params.hc_beta, "HC beta, [0, 1]")->capture_default_str();
  cmd->add_option("--sigma-c-mm", opts->params.bilateral_sigma_c_mm,
                  "Bilateral spatial sigma in mm (neighbourhood 2 sigma_c); 0 = mean edge length; the paper: slice step")
      ->capture_default_str();
  cmd->add_option("--sigma-s-mm", opts->params.bilateral_sigma_s_mm,
                  "Bilateral range sigma in mm; 0 = median neighbourhood offset deviation of the input")
      ->capture_default_str();
  cmd->add_flag("--ascii", opts->ascii, "ASCII STL / PLY instead of binary");
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_smooth(*opts); });
}

}  // namespace ctmesh::cli
