#pragma once
/// \file volume_summary.h
/// Summary statistics of a volume for `ctmesh info` and for reports: geometry,
/// slice positions, value range and a short histogram.

#include <nlohmann/json_fwd.hpp>

#include <string>
#include <vector>

#include "core/volume.h"

namespace ctmesh::io {

/// Parameters of summarize_volume().
struct SummaryParams {
  int histogram_bins = 12;  ///< equal-width bins between the minimum and maximum value; 1..1000. Default 12.
  /// Relative slice-step deviation above which the spacing is reported uneven. Default 0.01
  /// (1 % of the mean step, ALGORITHMS.md §0); >= 0.
  double uneven_tolerance = 0.01;
  /// Throws InvalidParameter naming the field when one is out of range.
  void validate() const;
};

/// What summarize_volume() computed.
struct VolumeSummary {
  int nx = 0, ny = 0, nz = 0;
  double spacing_x_mm = 0, spacing_y_mm = 0;
  double first_slice_z_mm = 0, last_slice_z_mm = 0;       ///< grid-frame slice offsets
  double min_step_mm = 0, mean_step_mm = 0, max_step_mm = 0; ///< 0 for one slice
  double unevenness = 0;           ///< Grid::slice_step_unevenness()
  bool uneven = false;             ///< unevenness > uneven_tolerance
  double extent_mm[3] = {0, 0, 0}; ///< centre-to-centre extent along i, j, k
  bool mirrored = false;           ///< det(axes) < 0
  std::string unit;                ///< "HU" or "raw"
  float min_value = 0, max_value = 0;
  double mean_value = 0;
  std::vector<double> histogram_edges;       ///< bins + 1 edges
  std::vector<std::size_t> histogram_counts; ///< bins counts
  std::vector<std::string> warnings;         ///< uneven spacing, values that do not look like HU, ...
};

/// Computes the summary (one pass over the samples).
/// \throws InvalidParameter for bad params, InvalidInput when the volume is invalid.
VolumeSummary summarize_volume(const Volume& volume, const SummaryParams& params = {});

/// JSON of a summary, including origin and axes of `grid`.
nlohmann::json to_json(const VolumeSummary& summary, const Grid& grid);

}  // namespace ctmesh::io
