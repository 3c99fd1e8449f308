#include "reconstruct_options.h"

#include "cli.h"

#include <cmath>
#include <exception>
#include <string>

namespace ctmesh::cli {

void add_reconstruct_options(CLI::App& cmd, ReconstructCliOptions& o) {
  cmd.add_option("--threshold", o.threshold_hu, "Bone threshold in the volume's units, HU for CT (default 200)");
  cmd.add_option("--segment", o.segment, "Segmentation: threshold or chan-vese (default threshold)")
      ->check(CLI::IsMember({"threshold", "chan-vese"}));
  cmd.add_option("--selection", o.selection,
                 "Components kept: body (inside the body outline, default), largest, or all (every one >= 100 mm3)")
      ->check(CLI::IsMember({"body", "largest", "all"}));
  cmd.add_option("--terr", o.t_err, "Cover error threshold T_err, > 0 (default 1e-5)");
  cmd.add_option("--ta", o.t_a, "Cover support factor T_a, > 0 (default: 3 if the slice step <= 0.6 mm, else 2)");
  cmd.add_option("--k", o.k, "Neighbours for normals and the bilateral filter, >= 3 (default 10, 4 on the own slice)");
  cmd.add_option("--bilateral", o.bilateral,
                 "Point filter: compensated (default, volume-preserving), literal (the paper's, shrinks ~3 %) or off")
      ->check(CLI::IsMember({"compensated", "literal", "off"}));
  cmd.add_option("--bilateral-strength", o.bilateral_strength,
                 "Compensated filter's step: auto (default: scaled by the noise it measures, n^2 / (n^2 + 0.025^2 mm^2)) "
                 "or full")
      ->check(CLI::IsMember({"auto", "full"}));
  cmd.add_option("--passes", o.passes, "Bilateral passes, >= 0 (default 1; the paper uses 3, which moves the volume ~0.3 %)");
  cmd.add_option("--psf-sigma-mm", o.psf_sigma_mm,
                 "Scanner blur (Gaussian PSF standard deviation, mm) to compensate: points move out by sigma^2 x mean "
                 "curvature and the surface is fitted to the grey values; 'when-blurred' (default: measured from the "
                 "grey values along the normals, compensated where it is at least a pixel), 'auto' (measured, always "
                 "compensated) or a number >= 0 (0 = off)")
      ->check(CLI::Validator(
          [](std::string& v) -> std::string {
            if (v == "auto" || v == "when-blurred") return {};
            const std::string bad = "must be 'when-blurred', 'auto' or a number >= 0 (got '" + v + "')";
            try {
              std::size_t used = 0;
              const double x = std::stod(v, &used);
              if (used != v.size() || !std::isfinite(x) || x < 0) return bad;
            } catch (const std::exception&) {
              return bad;
            }
            return {};
          },
          "when-blurred|auto|SIGMA"));
  cmd.add_option("--slice-thickness-mm", o.slice_thickness_mm,
                 "Slice profile (a box along the slice axis) compensated with the blur: its thickness in mm, > 0, "
                 "or 0 = none (default: the mean slice step)")
      ->check(CLI::NonNegativeNumber);
  cmd.add_flag("--no-image-fit", o.no_image_fit,
               "Where the PSF is known (given, or measured and compensated), skip the fit of the surface to the grey values "
               "through the imaging model (the thin bone the blur shrinks stays shrunk)");
  cmd.add_flag("--no-gap-samples", o.no_gap_samples, "Contours only (the paper literally; 19 deg normal error measured)");
  cmd.add_flag("--no-optimize", o.no_optimize, "Skip the mesh optimisation of ALGORITHMS.md 9.5");
  cmd.add_flag("--no-repair", o.no_repair,
               "Skip the local repair of what the optimisation leaves (cap flips, edge collapses, folds re-filled)");
  cmd.add_option("--spacing", o.spacing, "Image stacks only: voxel size X,Y,Z in mm");
  cmd.add_option("--slice-interp", o.slice_interp,
                 "Thick slices (experimental): 'auto' resamples between slices more than 4 pixels apart by "
                 "shape-based interpolation with partial-volume heights before the reconstruction (no PSF "
                 "compensation or image fit then; docs/thick_slices.md), 'off' (default)")
      ->check(CLI::IsMember({"off", "auto"}));
}

pipeline::ReconstructParams to_params(const ReconstructCliOptions& o) {
  pipeline::ReconstructParams p;
  p.segment.threshold = o.threshold_hu;
  p.segment.method = o.segment == "chan-vese" ? segment::Method::chan_vese : segment::Method::threshold;
  p.segment.selection = o.selection == "largest" ? segment::Selection::largest
                        : o.selection == "all"   ? segment::Selection::min_volume
                                                 : segment::Selection::body;
  p.contours.gap_samples = !o.no_gap_samples;
  p.normals.neighbourhood.k = o.k;
  p.normals.neighbourhood.own_slice = std::min(4, o.k);
  p.bilateral.neighbourhood = p.normals.neighbourhood;
  p.use_bilateral = o.bilateral != "off";
  p.bilateral.mode = o.bilateral == "literal" ? pointcloud::BilateralParams::Mode::literal
                                              : pointcloud::BilateralParams::Mode::compensated;
  p.bilateral.passes = o.passes;
  p.bilateral.adaptive_strength = o.bilateral_strength == "auto";
  if (o.psf_sigma_mm == "auto") {
    p.psf_mode = pipeline::ReconstructParams::PsfMode::always;
  } else if (o.psf_sigma_mm == "when-blurred") {
    p.psf_mode = pipeline::ReconstructParams::PsfMode::when_blurred;
  } else {
    p.psf_mode = pipeline::ReconstructParams::PsfMode::off;  // a number: given, or 0 = none
    p.blur.psf_sigma_mm = std::stod(o.psf_sigma_mm);         // checked by the option's validator
  }
  if (o.slice_thickness_mm == 0.0) p.slice_profile = false;
  else if (o.slice_thickness_mm > 0) p.blur.slice_thickness_mm = o.slice_thickness_mm;
  p.surface.cover.t_err = o.t_err;
  if (o.t_a > 0) {
    p.t_a_from_slice_step = false;
    p.surface.cover.t_a = o.t_a;
  }
  p.surface.use_optimize = !o.no_optimize;
  p.repair_defects = !o.no_repair;
  p.image_fit = !o.no_image_fit;
  p.slice_interp = o.slice_interp == "auto";
  p.validate();
  return p;
}

io::ReadVolumeParams to_read_params(const ReconstructCliOptions& o) {
  io::ReadVolumeParams rp;
  if (!o.spacing.empty()) {
    rp.stack_spacing_mm = parse_triple(o.spacing, "--spacing");
    rp.stack_spacing_given = true;
  }
  return rp;
}

}  // namespace ctmesh::cli
