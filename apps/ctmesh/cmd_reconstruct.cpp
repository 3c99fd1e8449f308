// `ctmesh reconstruct INPUT -o OUT.{stl,ply,obj,off,...}`: the seed paper's pipeline
// (pipeline/reconstruct.h): segmentation, sub-pixel contours with gap / cap samples,
// normals, bilateral filter, spherical cover + connectivity on the marching-cubes carrier,
// then the validity check of the final mesh. The mesh is written through exporters::export_mesh()
// (the dispatcher of `ctmesh export`), which applies the --gate (default print: closed, manifold,
// outward oriented, no self-intersections, ...) and the float32 check first: a failing mesh is
// not written (exit 1, the report names the failed rules) unless --gate none.

#include <cstdio>
#include <filesystem>
#include <sstream>

#include "commands.h"
#include "core/errors.h"
#include "exporters/export.h"
#include "io/read_volume.h"
#include "pipeline/reconstruct.h"
#include "reconstruct_options.h"

namespace ctmesh::cli {

namespace {

struct ReconstructOptions {
  std::string input;
  std::string output;
  ReconstructCliOptions recon;
  bool ascii = false;
  std::string gate = "print";
  CommonOptions common;
};

void run_reconstruct(const ReconstructOptions& o) {
  apply_common_options(o.common);
  const std::filesystem::path out(o.output);
  require_mesh_output(o.output);  // before a long run

  const pipeline::ReconstructParams p = to_params(o.recon);
  const io::ReadVolumeParams rp = to_read_params(o.recon);
  const io::ReadVolumeResult in = io::read_volume(o.input, rp);
  const pipeline::ReconstructResult r = pipeline::run_reconstruction(in.volume, p);

  exporters::ExportParams ep;
  ep.ascii = o.ascii;
  ep.source_description = "ctmesh reconstruct " + o.input;
  const Grid& g = in.volume.grid;
  std::ostringstream sp;
  sp << g.spacing_x_mm << " x " << g.spacing_y_mm << " x " << g.mean_slice_step_mm() << " mm";
  ep.voxel_spacing = sp.str();
  ep.gate = exporters::parse_gate_profile(o.gate);
  exporters::ExportReport written;
  bool refused = false;
  try {
    exporters::export_mesh(r.mesh, out, ep, &written);
  } catch (const GateFailed&) {
    refused = true;  // reported below, exit 1
  }
  nlohmann::json j;
  j["input"] = o.input;
  j["output"] = o.output;
  j["read"] = io::to_json(in.report);
  j["reconstruct"] = pipeline::to_json(r.report);
  j["export"] = exporters::to_json(written);
  if (written.gate_run) j["gate"] = check::to_json(written.gate);

  const auto& rep = r.report;
  const auto& c = rep.check;
  std::ostringstream h;
  char line[256];
  h << o.input << " -> " << o.output << "\n";
  std::snprintf(line, sizeof line, "  segment     %s, threshold %g: %zu voxels, %.1f mm3 (%.2f s)\n",
                segment::to_string(p.segment.method), o.recon.threshold_hu, rep.segment.voxels, rep.segment.volume_mm3,
                rep.seconds_segment);
  h << line;
  std::snprintf(line, sizeof line, "  points      %zu contour + %zu gap + %zu cap on %zu contours (%.2f s)\n",
                rep.contours.contour_points, rep.contours.gap_points, rep.contours.cap_points, rep.contours.contours,
                rep.seconds_points);
  h << line;
  std::snprintf(line, sizeof line, "  normals     %zu outliers removed, %zu unreliable (%.2f s)\n",
                rep.normals.outliers_distance + rep.normals.outliers_variation, rep.normals.unreliable, rep.seconds_normals);
  h << line;
  if (rep.bilateral_run) {
    std::snprintf(line, sizeof line, "  bilateral   %s, %d passes, sigma_c %.3f / sigma_s %.3f mm: mean move %.4f, max %.4f mm (%.2f s)\n",
                  o.recon.bilateral.c_str(), rep.bilateral.passes, rep.sigma_c_mm, rep.sigma_s_mm,
                  rep.bilateral.mean_displacement_mm, rep.bilateral.max_displacement_mm, rep.seconds_bilateral);
    h << line;
  }
  if (rep.psf_estimated) {
    const auto& e = rep.psf_estimate;
    if (e.ok)
      std::snprintf(line, sizeof line, "  psf         measured sigma %.3f mm in-plane (MAD %.3f, %zu of %zu profiles), %.3f mm axial: %s%s (%.2f s)\n",
                    e.sigma_mm, e.sigma_mad_mm, e.fitted, e.profiles, e.sigma_axial_mm,
                    rep.psf_compensated ? "compensated" : "not compensated, ", rep.psf_not_compensated_because.c_str(), e.seconds);
    else
      std::snprintf(line, sizeof line, "  psf         %s; no blur compensation\n", rep.psf_not_compensated_because.c_str());
    h << line;
  }
  if (rep.blur.run) {
    std::snprintf(line, sizeof line,
                  "  blur        PSF sigma %.3f mm, axial %.3f with the %.2f mm slice profile: mean shift %+.4f mm, max %.4f mm, %zu fits failed (%.2f s)\n",
                  rep.blur.psf_sigma_mm, rep.blur.sigma_axial_total_mm, rep.blur.slice_thickness_mm, rep.blur.mean_shift_mm, rep.blur.max_abs_shift_mm,
                  rep.blur.fits_failed, rep.seconds_blur);
    h << line;
  }
  if (rep.image_fit.run || !rep.image_fit.skipped_because.empty()) {
    h << "  image fit   " << (rep.image_fit.run ? rep.image_fit.why : "not run: " + rep.image_fit.skipped_because);
    std::snprintf(line, sizeof line, " (%.2f s)\n", rep.seconds_image_fit);
    h << line;
  }
  std::snprintf(line, sizeof line, "  surface     %zu spheres (T_err %g, T_a %g), %zu vertices, %zu triangles (carrier %.2f s, cover+mesh %.2f s)\n",
                rep.surface.cover.spheres, p.surface.cover.t_err, rep.t_a, rep.vertices, rep.triangles,
                rep.seconds_carrier, rep.seconds_surface);
  h << line;
  if (rep.repair_run) {
    const auto& rr = rep.repair;
    std::snprintf(line, sizeof line,
                  "  repair      %zu caps flipped, %zu split, %zu edges collapsed, %zu vertices moved, %zu faces removed and %zu holes "
                  "re-filled, %zu shells removed: %zu -> %zu faces (%.2f s)\n",
                  rr.degenerate_edges_flipped, rr.degenerate_edges_split, rr.degenerate_edges_collapsed,
                  rr.degenerate_vertices_moved, rr.degenerate_faces_removed + rr.self_intersecting_faces_removed, rr.holes_filled,
                  rr.components_removed, rr.input_faces, rr.output_faces, rep.seconds_repair);
    h << line;
  }
  if (rep.check_run) {
    std::snprintf(line, sizeof line, "  check       closed %s, manifold %s, oriented %s, self-intersections %zu, area %.1f mm2, volume %.1f mm3\n",
                  c.closed() ? "yes" : "no", c.manifold() ? "yes" : "no", c.oriented() && c.outward() ? "yes" : "no",
                  c.self_intersections.intersecting_pairs.count, c.area_mm2, c.volume_mm3);
    h << line;
    std::snprintf(line, sizeof line, "  topology    %d shells, genus %d; carrier (MC of the selection) %d shells, genus %d\n",
                  c.topology.components.count, rep.genus, rep.carrier.components_kept, rep.carrier_genus);
    h << line;
  }
  std::snprintf(line, sizeof line, "  total       %.2f s\n", rep.seconds_total);
  h << line;
  h << "  export      (gated, exporters::export_mesh) " << exporters::format_report(written);
  std::vector<std::string> warnings = in.report.warnings;
  warnings.insert(warnings.end(), rep.warnings.begin(), rep.warnings.end());
  print_warnings(o.common, "reconstruct", warnings);
  emit_report(o.common, j, h.str());
  if (refused) {
    std::fprintf(stderr, "ctmesh reconstruct: %s: not written: %s\n", o.output.c_str(), written.refusal.c_str());
    throw CLI::RuntimeError(kCheckFailed);
  }
}

}  // namespace

void register_reconstruct(CLI::App& app) {
  auto opts = std::make_shared<ReconstructOptions>();
  auto* cmd = app.add_subcommand("reconstruct",
                                 "CT volume -> smooth, watertight triangle mesh (the seed paper's pipeline; ALGORITHMS.md)");
  cmd->add_option("input", opts->input,
                  "Volume: .nrrd/.nhdr, .mha/.mhd, .nii/.nii.gz, a DICOM folder, or a folder/glob of PNG/TIFF slices")
      ->required();
  cmd->add_option("-o,--output", opts->output, "Output mesh (.stl, .ply, .obj, .off, .3mf, .glb, .gltf)")->required();
  add_reconstruct_options(*cmd, opts->recon);
  cmd->add_flag("--ascii", opts->ascii, "Text STL / PLY instead of binary");
  cmd->add_option("--gate", opts->gate, "Gate before writing -o: print (default), fem or none (write whatever comes out)")
      ->check(CLI::IsMember({"print", "fem", "none"}));
  add_common_options(*cmd, opts->common);
  cmd->callback([opts]() { run_reconstruct(*opts); });
}

}  // namespace ctmesh::cli
