#include "io/volume_summary.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "core/errors.h"

namespace ctmesh::io {

void SummaryParams::validate() const {
  if (histogram_bins < 1 || histogram_bins > 1000)
    throw InvalidParameter("SummaryParams.histogram_bins = " + std::to_string(histogram_bins) + " must be in 1..1000");
  if (!(uneven_tolerance >= 0.0))
    throw InvalidParameter("SummaryParams.uneven_tolerance = " + std::to_string(uneven_tolerance) + " must be >= 0");
}

VolumeSummary summarize_volume(const Volume& v, const SummaryParams& params) {
  params.validate();
  v.validate();
  const Grid& g = v.grid;
  VolumeSummary s;
  s.nx = g.nx;
  s.ny = g.ny;
  s.nz = g.nz;
  s.spacing_x_mm = g.spacing_x_mm;
  s.spacing_y_mm = g.spacing_y_mm;
  s.first_slice_z_mm = g.slice_z_mm.front();
  s.last_slice_z_mm = g.slice_z_mm.back();
  if (g.nz > 1) {
    s.min_step_mm = std::numeric_limits<double>::infinity();
    for (std::size_t k = 1; k < g.slice_z_mm.size(); ++k) {
      const double step = g.slice_z_mm[k] - g.slice_z_mm[k - 1];
      s.min_step_mm = std::min(s.min_step_mm, step);
      s.max_step_mm = std::max(s.max_step_mm, step);
    }
    s.mean_step_mm = g.mean_slice_step_mm();
    s.unevenness = g.slice_step_unevenness();
    s.uneven = s.unevenness > params.uneven_tolerance;
  }
  s.extent_mm[0] = (g.nx - 1) * g.spacing_x_mm;
  s.extent_mm[1] = (g.ny - 1) * g.spacing_y_mm;
  s.extent_mm[2] = s.last_slice_z_mm - s.first_slice_z_mm;
  s.mirrored = g.mirrored();
  s.unit = to_string(v.unit);
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  double sum = 0.0;
  for (float x : v.values) {
    lo = std::min(lo, x);
    hi = std::max(hi, x);
    sum += x;
  }
  s.min_value = lo;
  s.max_value = hi;
  s.mean_value = sum / static_cast<double>(v.values.size());
  const int bins = params.histogram_bins;
  s.histogram_edges.resize(static_cast<std::size_t>(bins) + 1);
  const double width = hi > lo ? (static_cast<double>(hi) - lo) / bins : 1.0;
  for (int b = 0; b <= bins; ++b) s.histogram_edges[static_cast<std::size_t>(b)] = lo + b * width;
  s.histogram_counts.assign(static_cast<std::size_t>(bins), 0);
  for (float x : v.values) {
    const int b = std::min(bins - 1, static_cast<int>((x - lo) / width));
    ++s.histogram_counts[static_cast<std::size_t>(std::max(0, b))];
  }
  if (s.uneven) {
    std::ostringstream w;
    w << "uneven slice spacing: steps " << s.min_step_mm << " .. " << s.max_step_mm << " mm (mean " << s.mean_step_mm
      << " mm, deviation up to " << s.unevenness * 100.0 << " %)";
    s.warnings.push_back(w.str());
  }
  if (v.unit == ValueUnit::hounsfield) {
    if (lo > -500.0f) s.warnings.push_back("values do not look like HU: no air (minimum " + std::to_string(lo) + " > -500)");
    if (lo < -3100.0f || hi > 40000.0f)
      s.warnings.push_back("values do not look like HU: range " + std::to_string(lo) + " .. " + std::to_string(hi) +
                           " is outside -3100 .. 40000");
  }
  return s;
}

nlohmann::json to_json(const VolumeSummary& s, const Grid& g) {
  nlohmann::json j;
  j["dimensions"] = {s.nx, s.ny, s.nz};
  j["spacing_mm"] = {s.spacing_x_mm, s.spacing_y_mm, s.mean_step_mm};
  j["origin_lps_mm"] = {g.origin_lps_mm.x(), g.origin_lps_mm.y(), g.origin_lps_mm.z()};
  nlohmann::json axes = nlohmann::json::array();
  for (int c = 0; c < 3; ++c) axes.push_back({g.axes(0, c), g.axes(1, c), g.axes(2, c)});
  j["axes_lps"] = axes;
  j["mirrored"] = s.mirrored;
  j["slices"] = {{"count", s.nz},
                 {"first_z_mm", s.first_slice_z_mm},
                 {"last_z_mm", s.last_slice_z_mm},
                 {"min_step_mm", s.min_step_mm},
                 {"mean_step_mm", s.mean_step_mm},
                 {"max_step_mm", s.max_step_mm},
                 {"unevenness", s.unevenness},
                 {"uneven", s.uneven}};
  if (s.uneven) j["slices"]["z_mm"] = g.slice_z_mm;
  j["extent_mm"] = {s.extent_mm[0], s.extent_mm[1], s.extent_mm[2]};
  j["unit"] = s.unit;
  j["values"] = {{"min", s.min_value}, {"max", s.max_value}, {"mean", s.mean_value}};
  j["histogram"] = {{"edges", s.histogram_edges}, {"counts", s.histogram_counts}};
  j["warnings"] = s.warnings;
  return j;
}

}  // namespace ctmesh::io
