#pragma once
// The reconstruction options shared by `ctmesh reconstruct` and `ctmesh run`: one set of
// flags, one mapping onto pipeline::ReconstructParams.

#include <CLI/CLI.hpp>

#include <string>

#include "io/read_volume.h"
#include "pipeline/reconstruct.h"

namespace ctmesh::cli {

struct ReconstructCliOptions {
  double threshold_hu = 200.0;
  std::string segment = "threshold";
  std::string selection = "body";
  double t_err = 1e-5;
  double t_a = 0.0;  // 0: from the slice step
  int k = 10;
  std::string bilateral = "compensated";
  std::string bilateral_strength = "auto";
  int passes = pointcloud::BilateralParams{}.passes;  // the library default (1; see bilateral.h)
  double slice_thickness_mm = -1.0;  // < 0: the mean slice step; 0: no slice-profile compensation
  std::string psf_sigma_mm = "when-blurred";  // "when-blurred", "auto" (measured) or a sigma ("0": none)
  bool no_gap_samples = false;
  bool no_optimize = false;
  bool no_repair = false;
  std::string slice_interp = "off";  ///< issue #25: off | auto
  bool no_image_fit = false;
  std::string spacing;
};

/// Adds --threshold, --segment, --selection, --terr, --ta, --k, --bilateral, --bilateral-strength, --passes, --psf-sigma-mm,
/// --no-gap-samples, --no-optimize, --no-repair and --spacing to `cmd`.
void add_reconstruct_options(CLI::App& cmd, ReconstructCliOptions& o);

/// The pipeline parameters of these options (validated).
pipeline::ReconstructParams to_params(const ReconstructCliOptions& o);

/// The reader parameters of these options (--spacing for image stacks).
io::ReadVolumeParams to_read_params(const ReconstructCliOptions& o);

}  // namespace ctmesh::cli
