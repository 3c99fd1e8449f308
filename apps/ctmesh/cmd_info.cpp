// `ctmesh info INPUT`: reads a volume (any format of io/read_volume.h) and prints
// its geometry, slice positions, value range, a short histogram and warnings.

#include <cstdio>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "commands.h"
#include "core/errors.h"
#include "io/read_volume.h"
#include "io/volume_summary.h"

namespace ctmesh::cli {

namespace {

struct InfoOptions {
  std::string input;
  std::string spacing;
  std::string rescale;
  std::string unit = "auto";
  int bins = 12;
  CommonOptions common;
};

std::string fmt(double v, int prec = 6) {
  std::ostringstream s;
  s << std::setprecision(prec) << v;
  return s.str();
}

std::string vec3(const Eigen::Vector3d& v, int prec = 6) {
  return "(" + fmt(v.x(), prec) + ", " + fmt(v.y(), prec) + ", " + fmt(v.z(), prec) + ")";
}

void run_info(const InfoOptions& o) {
  apply_common_options(o.common);
  io::ReadVolumeParams p;
  if (!o.spacing.empty()) {
    p.stack_spacing_mm = parse_triple(o.spacing, "--spacing");
    p.stack_spacing_given = true;
  }
  if (!o.rescale.empty()) {
    std::stringstream s(o.rescale);
    std::string a, b, extra;
    if (!std::getline(s, a, ',') || !std::getline(s, b, ',') || std::getline(s, extra, ','))
      throw InvalidParameter("--rescale: expected SLOPE,INTERCEPT, got '" + o.rescale + "'");
    try {
      p.stack_rescale_slope = std::stod(a);
      p.stack_rescale_intercept = std::stod(b);
    } catch (const std::exception&) {
      throw InvalidParameter("--rescale: expected two numbers SLOPE,INTERCEPT, got '" + o.rescale + "'");
    }
    p.stack_rescale_to_hu = true;
  }
  if (o.unit == "hu") p.unit = io::UnitOverride::hounsfield;
  else if (o.unit == "raw") p.unit = io::UnitOverride::raw;
  io::SummaryParams sp;
  sp.histogram_bins = o.bins;
  sp.validate();

  const auto r = io::read_volume(o.input, p);
  const auto s = io::summarize_volume(r.volume, sp);
  const Grid& g = r.volume.grid;

  // Warnings of the reader and of the summary, without repeating one topic.
  std::vector<std::string> warnings = r.report.warnings;
  for (const auto& w : s.warnings) {
    bool dup = false;
    for (const auto& x : warnings) dup |= x.compare(0, 20, w, 0, 20) == 0;
    if (!dup) warnings.push_back(w);
  }

  nlohmann::json j;
  j["input"] = o.input;
  j["read"] = io::to_json(r.report);
  j["volume"] = io::to_json(s, g);
  j["warnings"] = warnings;

  std::ostringstream h;
  h << o.input << "\n";
  h << "  format      " << r.report.format << " (" << r.report.stored_type << ", " << r.report.encoding << ", "
    << r.report.files_read << (r.report.files_read == 1 ? " file" : " files") << ")\n";
  h << "  dimensions  " << g.nx << " x " << g.ny << " x " << g.nz << "\n";
  h << "  spacing     " << fmt(g.spacing_x_mm) << " x " << fmt(g.spacing_y_mm) << " x " << fmt(s.mean_step_mm)
    << " mm" << (s.uneven ? " (mean slice step; uneven)" : "") << "\n";
  h << "  origin      " << vec3(g.origin_lps_mm) << " mm LPS (centre of voxel 0,0,0)\n";
  h << "  directions  i " << vec3(g.axes.col(0), 4) << "  j " << vec3(g.axes.col(1), 4) << "  k "
    << vec3(g.axes.col(2), 4) << (s.mirrored ? "  (left-handed)" : "") << "\n";
  h << "  frame       " << r.report.declared_space << " -> LPS\n";
  h << "  slices      " << g.nz << " at z = " << fmt(s.first_slice_z_mm) << " .. " << fmt(s.last_slice_z_mm)
    << " mm; step min " << fmt(s.min_step_mm) << " / mean " << fmt(s.mean_step_mm) << " / max " << fmt(s.max_step_mm)
    << " mm\n";
  if (r.report.gantry_tilt_deg != 0.0)
    h << "  tilt        " << fmt(r.report.gantry_tilt_deg) << " deg" << (r.report.tilt_resampled ? " (resampled)" : "")
      << "\n";
  h << "  values      " << fmt(s.min_value) << " .. " << fmt(s.max_value) << " " << s.unit << " (mean "
    << fmt(s.mean_value, 5) << "; unit from " << r.report.unit_reason << ")\n";
  if (r.report.rescale_slope != 1.0 || r.report.rescale_intercept != 0.0)
    h << "  rescale     slope " << fmt(r.report.rescale_slope) << ", intercept " << fmt(r.report.rescale_intercept)
      << (r.report.per_slice_rescale ? " (per slice)" : "") << "\n";
  h << "  histogram\n";
  std::size_t peak = 1;
  for (auto c : s.histogram_counts) peak = std::max(peak, c);
  const double total = static_cast<double>(g.voxel_count());
  for (std::size_t b = 0; b < s.histogram_counts.size(); ++b) {
    char line[160];
    std::snprintf(line, sizeof line, "    %10.1f .. %10.1f  %6.2f %%  ", s.histogram_edges[b], s.histogram_edges[b + 1],
                  100.0 * static_cast<double>(s.histogram_counts[b]) / total);
    h << line << std::string(static_cast<std::size_t>(30.0 * static_cast<double>(s.histogram_counts[b]) / peak + 0.5), '#')
      << "\n";
  }
  for (const auto& w : warnings) h << "  warning: " << w << "\n";
  emit_report(o.common, j, h.str());
}

}  // namespace

void register_info(CLI::App& app) {
  auto opts = std::make_shared<InfoOptions>();
  auto* cmd = app.add_subcommand(
      "info", "Print geometry, slice positions, value range, a histogram and warnings of a CT volume");
  cmd->add_option("input", opts->input,
                  "Volume: .nrrd/.nhdr, .mha/.mhd, .nii/.nii.gz, a DICOM folder, or a folder/glob of PNG/TIFF slices")
      ->required();
  cmd->add_option("--spacing", opts->spacing, "Image stacks only: voxel size X,Y,Z in mm (default 1,1,1)");
  cmd->add_option("--rescale", opts->rescale,
                  "Image stacks only: SLOPE,INTERCEPT of a linear rescale to HU (value = stored * slope + intercept)");
  cmd->add_option("--unit", opts->unit, "Value unit: auto (from file / value range), hu or raw (default auto)")
      ->check(CLI::IsMember({"auto", "hu", "raw"}));
  cmd->add_option("--bins", opts->bins, "Histogram bins, 1..1000 (default 12)");
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_info(*opts); });
}

}  // namespace ctmesh::cli
