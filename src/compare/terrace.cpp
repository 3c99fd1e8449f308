// The terrace index of compare.h (issue #25): mean |H| by the phase of a vertex between the
// slices. Sequential sums in vertex order: deterministic.
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iomanip>
#include <sstream>
#include <unordered_map>

#include "compare/compare.h"
#include "core/errors.h"
#include "curvature/curvature.h"

namespace ctmesh::compare {

namespace {
constexpr double kPi = 3.14159265358979323846;

std::string num(double v, int prec = 3) {
  if (std::isnan(v)) return "–";
  std::ostringstream s;
  s << std::fixed << std::setprecision(prec) << v;
  return s.str();
}
}  // namespace

void TerraceParams::validate() const {
  if (!(band_steps > 0.0 && band_steps < 0.25))
    throw InvalidParameter("TerraceParams::band_steps = " + std::to_string(band_steps) + ": must be in (0, 0.25)");
  if (!(reference_lo_steps >= 0.0 && reference_lo_steps < reference_hi_steps && reference_hi_steps <= 0.5))
    throw InvalidParameter("TerraceParams::reference_lo_steps / reference_hi_steps = " +
                           std::to_string(reference_lo_steps) + " / " + std::to_string(reference_hi_steps) +
                           ": need 0 <= lo < hi <= 0.5");
  if (!(exclude_normal_deg >= 0.0 && exclude_normal_deg < 90.0))
    throw InvalidParameter("TerraceParams::exclude_normal_deg = " + std::to_string(exclude_normal_deg) +
                           ": must be in [0, 90)");
  if (!(clip_quantile > 0.5 && clip_quantile <= 1.0))
    throw InvalidParameter("TerraceParams::clip_quantile = " + std::to_string(clip_quantile) + ": must be in (0.5, 1]");
  if (profile_bins < 1 || profile_bins > 100)
    throw InvalidParameter("TerraceParams::profile_bins = " + std::to_string(profile_bins) + ": must be in [1, 100]");
}

TerraceStats terrace_index(const TriangleMesh& mesh, const Grid& grid, const TerraceParams& params) {
  params.validate();
  if (grid.nz < 2 || grid.slice_z_mm.size() < 2)
    throw InvalidInput("terrace index: the grid has " + std::to_string(grid.slice_z_mm.size()) +
                       " slice(s); it needs at least 2");
  const std::size_t nv = mesh.vertices.size();
  const curvature::CurvatureResult curv = curvature::mean_curvature(mesh);

  // Area-weighted vertex normals; vertices on an edge not shared by exactly two faces are
  // left out (their H is 0 by mean_curvature's convention, not a measurement).
  std::vector<Eigen::Vector3d> normal(nv, Eigen::Vector3d::Zero());
  std::vector<char> has_face(nv, 0), boundary(nv, 0);
  std::unordered_map<std::uint64_t, int> edge_uses;
  edge_uses.reserve(mesh.triangles.size() * 2);
  for (const auto& t : mesh.triangles) {
    bool ok = true;
    for (int c = 0; c < 3; ++c)
      if (t[c] < 0 || static_cast<std::size_t>(t[c]) >= nv) ok = false;
    if (!ok) continue;
    const Eigen::Vector3d n =
        (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]);
    for (int c = 0; c < 3; ++c) {
      normal[t[c]] += n;
      has_face[t[c]] = 1;
      const auto a = static_cast<std::uint64_t>(std::min(t[c], t[(c + 1) % 3]));
      const auto b = static_cast<std::uint64_t>(std::max(t[c], t[(c + 1) % 3]));
      ++edge_uses[(a << 32) | b];
    }
  }
  for (const auto& [key, uses] : edge_uses)
    if (uses != 2) boundary[key >> 32] = boundary[key & 0xffffffffULL] = 1;

  const Eigen::Vector3d slice_normal = grid.axes.col(2).normalized();
  const double cos_exclude = std::cos(params.exclude_normal_deg * kPi / 180.0);
  const double last = static_cast<double>(grid.slice_z_mm.size() - 1);
  TerraceStats st;
  st.mean_slice_step_mm = grid.mean_slice_step_mm();
  st.profile_mean_abs_h_per_mm.assign(static_cast<std::size_t>(params.profile_bins), 0.0);
  st.profile_vertices.assign(static_cast<std::size_t>(params.profile_bins), 0);
  std::vector<std::pair<double, double>> used;  // (phase distance d, |H|) per used vertex
  used.reserve(nv);
  for (std::size_t v = 0; v < nv; ++v) {
    if (!has_face[v]) continue;  // not a surface vertex
    if (boundary[v] || !mesh.vertices[v].allFinite()) {
      ++st.excluded_boundary;
      continue;
    }
    const double k = grid.fractional_slice(grid.to_grid(mesh.vertices[v]).z());
    if (k < 0.0 || k > last) {
      ++st.excluded_outside;
      continue;
    }
    const double nn = normal[v].norm();
    if (!(nn > 0.0) || std::abs(normal[v].dot(slice_normal)) / nn >= cos_exclude) {
      ++st.excluded_normal;
      continue;
    }
    const double t = k - std::floor(k);
    used.emplace_back(std::min(t, 1.0 - t), std::abs(curv.mean_curvature_per_mm[v]));
  }
  st.used_vertices = used.size();
  if (!used.empty()) {
    std::vector<double> h(used.size());
    for (std::size_t u = 0; u < used.size(); ++u) h[u] = used[u].second;
    const auto q = static_cast<std::size_t>(std::floor(params.clip_quantile * static_cast<double>(h.size() - 1)));
    std::nth_element(h.begin(), h.begin() + static_cast<std::ptrdiff_t>(q), h.end());
    st.clip_per_mm = h[q];
  }
  double sum_c = 0.0, sum_h = 0.0, sum_r = 0.0;
  for (const auto& [d, h_raw] : used) {
    const double h = params.clip_quantile < 1.0 ? std::min(h_raw, st.clip_per_mm) : h_raw;
    if (d <= params.band_steps) {
      sum_c += h;
      ++st.centre_vertices;
    }
    if (d >= 0.5 - params.band_steps) {
      sum_h += h;
      ++st.halfway_vertices;
    }
    if (d >= params.reference_lo_steps && d <= params.reference_hi_steps) {
      sum_r += h;
      ++st.reference_vertices;
    }
    const auto bin = std::min<std::size_t>(static_cast<std::size_t>(d / 0.5 * params.profile_bins),
                                           static_cast<std::size_t>(params.profile_bins - 1));
    st.profile_mean_abs_h_per_mm[bin] += h;
    ++st.profile_vertices[bin];
  }
  for (std::size_t b = 0; b < st.profile_vertices.size(); ++b)
    if (st.profile_vertices[b] > 0) st.profile_mean_abs_h_per_mm[b] /= static_cast<double>(st.profile_vertices[b]);
  if (st.centre_vertices) st.centre_mean_abs_h_per_mm = sum_c / static_cast<double>(st.centre_vertices);
  if (st.halfway_vertices) st.halfway_mean_abs_h_per_mm = sum_h / static_cast<double>(st.halfway_vertices);
  if (st.reference_vertices) st.reference_mean_abs_h_per_mm = sum_r / static_cast<double>(st.reference_vertices);
  if (st.reference_vertices && st.reference_mean_abs_h_per_mm > 0.0) {
    if (st.centre_vertices) st.centre_ratio = st.centre_mean_abs_h_per_mm / st.reference_mean_abs_h_per_mm;
    if (st.halfway_vertices) st.halfway_ratio = st.halfway_mean_abs_h_per_mm / st.reference_mean_abs_h_per_mm;
    if (st.centre_vertices && st.halfway_vertices) st.index = std::max(st.centre_ratio, st.halfway_ratio);
  }
  return st;
}

nlohmann::json to_json(const TerraceStats& s) {
  auto opt = [](double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); };
  return {{"index", opt(s.index)},
          {"centre_ratio", opt(s.centre_ratio)},
          {"halfway_ratio", opt(s.halfway_ratio)},
          {"centre_mean_abs_h_per_mm", s.centre_mean_abs_h_per_mm},
          {"halfway_mean_abs_h_per_mm", s.halfway_mean_abs_h_per_mm},
          {"reference_mean_abs_h_per_mm", s.reference_mean_abs_h_per_mm},
          {"centre_vertices", s.centre_vertices},
          {"halfway_vertices", s.halfway_vertices},
          {"reference_vertices", s.reference_vertices},
          {"used_vertices", s.used_vertices},
          {"excluded_normal", s.excluded_normal},
          {"excluded_outside", s.excluded_outside},
          {"excluded_boundary", s.excluded_boundary},
          {"profile_mean_abs_h_per_mm", s.profile_mean_abs_h_per_mm},
          {"profile_vertices", s.profile_vertices},
          {"mean_slice_step_mm", s.mean_slice_step_mm},
          {"clip_per_mm", s.clip_per_mm}};
}

std::string format_terrace_markdown(const std::vector<std::pair<std::string, TerraceStats>>& rows) {
  std::ostringstream o;
  const double step = rows.empty() ? 0.0 : rows.front().second.mean_slice_step_mm;
  o << "### Terrace index (slice step " << num(step, 3)
    << " mm): mean |H| at a slice centre (d <= 0.1 step) or half-way (d >= 0.4), over 0.2 <= d <= 0.3\n\n";
  o << "| mesh | index | centre / ref | half-way / ref | centre |H| 1/mm | half-way |H| | ref |H| | vertices used | "
       "left out (normal / outside / boundary) | |H| clipped at | |H| profile d = 0 .. 0.5 |\n";
  o << "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& [name, s] : rows) {
    o << "| " << name << " | " << num(s.index, 2) << " | " << num(s.centre_ratio, 2) << " | "
      << num(s.halfway_ratio, 2) << " | " << num(s.centre_mean_abs_h_per_mm, 3) << " | "
      << num(s.halfway_mean_abs_h_per_mm, 3) << " | " << num(s.reference_mean_abs_h_per_mm, 3) << " | "
      << s.used_vertices << " | " << s.excluded_normal << " / " << s.excluded_outside << " / " << s.excluded_boundary
      << " | " << num(s.clip_per_mm, 3) << " |";
    for (std::size_t b = 0; b < s.profile_mean_abs_h_per_mm.size(); ++b)
      o << (b ? " " : " ") << num(s.profile_mean_abs_h_per_mm[b], 3);
    o << " |\n";
  }
  return o.str();
}

}  // namespace ctmesh::compare
