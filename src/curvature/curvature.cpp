#include "curvature/curvature.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>

#include "check/edge_table.h"
#include "check/measures.h"
#include "core/errors.h"

namespace ctmesh::curvature {
namespace {

/// Nearest-rank quantile of sorted values, q in [0, 1].
double quantile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return 0.0;
  const double pos = q * static_cast<double>(sorted.size() - 1);
  const auto i = static_cast<std::size_t>(std::llround(pos));
  return sorted[std::min(i, sorted.size() - 1)];
}

/// sRGB-encoded component to linear light (IEC 61966-2-1), so that the control colours below can
/// be written as the familiar sRGB values while the output is linear as glTF COLOR_0 requires.
float srgb_to_linear(double c) {
  const double l = c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
  return static_cast<float>(l);
}

struct Rgb {
  double r, g, b;
};

/// Piecewise-linear interpolation in sRGB (where the maps are perceptually even) over equally
/// spaced control colours, then converted to linear light; t in [0, 1].
std::array<float, 3> ramp(const Rgb* stops, int n, double t) {
  t = std::clamp(t, 0.0, 1.0);
  const double pos = t * (n - 1);
  const int i = std::min(static_cast<int>(pos), n - 2);
  const double w = pos - i;
  const Rgb& a = stops[i];
  const Rgb& b = stops[i + 1];
  return {std::clamp(srgb_to_linear((1 - w) * a.r + w * b.r), 0.0f, 1.0f),
          std::clamp(srgb_to_linear((1 - w) * a.g + w * b.g), 0.0f, 1.0f),
          std::clamp(srgb_to_linear((1 - w) * a.b + w * b.b), 0.0f, 1.0f)};
}

// Moreland's cool-warm end points with white in the middle (sRGB).
constexpr Rgb kDiverging[] = {{0.230, 0.299, 0.754}, {1.0, 1.0, 1.0}, {0.706, 0.016, 0.150}};
// Five samples of matplotlib's viridis at 0, 0.25, 0.5, 0.75, 1 (sRGB).
constexpr Rgb kSequential[] = {
    {0.267, 0.005, 0.329}, {0.229, 0.322, 0.546}, {0.128, 0.567, 0.551}, {0.369, 0.789, 0.383}, {0.993, 0.906, 0.144}};

}  // namespace

void CurvatureParams::validate() const {
  if (!(clamp_percentile >= 0.0 && clamp_percentile < 0.5))
    throw InvalidParameter("CurvatureParams::clamp_percentile must be in [0, 0.5), got " + std::to_string(clamp_percentile));
}

CurvatureResult mean_curvature(const TriangleMesh& mesh, const CurvatureParams& params) {
  params.validate();
  const std::size_t nv = mesh.vertices.size();
  const std::size_t nf = mesh.triangles.size();
  CurvatureResult result;
  result.mean_curvature_per_mm.assign(nv, 0.0);

  // Faces that take part: valid indices, finite, non-zero area.
  std::vector<std::uint8_t> use(nf, 0);
  for (std::size_t f = 0; f < nf; ++f) {
    const auto& t = mesh.triangles[f];
    if (!check::detail::face_is_valid(t, nv)) continue;
    const double a = check::triangle_area(mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]);
    use[f] = std::isfinite(a) && a > 0.0 ? 1 : 0;
  }

  // A vertex is excluded when it touches an edge that is not shared by exactly two consistently
  // oriented faces: its one-ring is not a closed disc, so the cotangent formula is meaningless there.
  std::vector<std::uint8_t> excluded(nv, 0);
  const check::detail::EdgeTable table = check::detail::build_edge_table(mesh, use);
  for (const auto& e : table.edges)
    if (e.count != 2 || e.forward != 1) excluded[e.a] = excluded[e.b] = 1;

  std::vector<Eigen::Vector3d> laplace(nv, Eigen::Vector3d::Zero());  // Σ (cot α + cot β)(x_j − x_i)
  std::vector<Eigen::Vector3d> normal(nv, Eigen::Vector3d::Zero());   // Σ face area vectors
  std::vector<double> area(nv, 0.0);                                  // mixed area
  std::vector<std::uint8_t> touched(nv, 0);
  for (std::size_t f = 0; f < nf; ++f) {
    if (!use[f]) continue;
    const auto& t = mesh.triangles[f];
    const Eigen::Vector3d* p[3] = {&mesh.vertices[t[0]], &mesh.vertices[t[1]], &mesh.vertices[t[2]]};
    const Eigen::Vector3d n2 = (*p[1] - *p[0]).cross(*p[2] - *p[0]);  // twice the area vector
    const double face_area = 0.5 * n2.norm();
    double cot[3];
    bool obtuse[3];
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d u = *p[(k + 1) % 3] - *p[k];
      const Eigen::Vector3d v = *p[(k + 2) % 3] - *p[k];
      // cot of the angle at corner k = (u·v) / |u × v|; |u × v| = 2 · area for every corner.
      cot[k] = u.dot(v) / (2.0 * face_area);
      obtuse[k] = u.dot(v) < 0.0;
    }
    const bool any_obtuse = obtuse[0] || obtuse[1] || obtuse[2];
    for (int k = 0; k < 3; ++k) {
      const int i = t[k];
      // Edge (i, j) is opposite corner l; edge (i, l) is opposite corner j.
      const Eigen::Vector3d eij = *p[(k + 1) % 3] - *p[k];
      const Eigen::Vector3d eil = *p[(k + 2) % 3] - *p[k];
      laplace[i] += cot[(k + 2) % 3] * eij + cot[(k + 1) % 3] * eil;
      normal[i] += 0.5 * n2;
      touched[i] = 1;
      // Mixed area (Meyer et al. 2003, Fig. 4): Voronoi area for non-obtuse triangles, otherwise
      // half (obtuse at this corner) or a quarter of the triangle area.
      if (!any_obtuse)
        area[i] += (eij.squaredNorm() * cot[(k + 2) % 3] + eil.squaredNorm() * cot[(k + 1) % 3]) / 8.0;
      else
        area[i] += obtuse[k] ? face_area / 2.0 : face_area / 4.0;
    }
  }

  std::vector<double> interior;
  interior.reserve(nv);
  CurvatureReport& rep = result.report;
  for (std::size_t v = 0; v < nv; ++v) {
    if (!touched[v] || excluded[v] || !(area[v] > 0.0)) {
      if (touched[v] || excluded[v]) ++rep.boundary_vertices;
      continue;
    }
    const Eigen::Vector3d delta = laplace[v] / (2.0 * area[v]);  // = −2 H n
    const double h = 0.5 * delta.norm();
    const double hs = delta.dot(normal[v]) > 0.0 ? -h : h;
    result.mean_curvature_per_mm[v] = hs;
    interior.push_back(hs);
  }
  if (!interior.empty()) {
    double sum = 0.0;
    for (double h : interior) sum += h;
    rep.mean_per_mm = sum / static_cast<double>(interior.size());
    std::sort(interior.begin(), interior.end());
    rep.min_per_mm = interior.front();
    rep.max_per_mm = interior.back();
    rep.lo_per_mm = quantile(interior, params.clamp_percentile);
    rep.hi_per_mm = quantile(interior, 1.0 - params.clamp_percentile);
  }
  return result;
}

std::vector<std::array<float, 3>> colour_map(const std::vector<double>& values, double lo, double hi, ColourMap map) {
  if (!std::isfinite(lo) || !std::isfinite(hi) || lo > hi)
    throw InvalidParameter("colour_map: need finite lo <= hi, got lo = " + std::to_string(lo) + ", hi = " + std::to_string(hi));
  std::vector<std::array<float, 3>> out;
  out.reserve(values.size());
  const float grey = srgb_to_linear(0.5);
  const double scale = std::max(std::abs(lo), std::abs(hi));
  for (double v : values) {
    if (std::isnan(v)) {
      out.push_back({grey, grey, grey});
      continue;
    }
    double t;
    if (map == ColourMap::diverging) {
      t = scale > 0.0 ? 0.5 + 0.5 * std::clamp(v / scale, -1.0, 1.0) : 0.5;
      out.push_back(ramp(kDiverging, 3, t));
    } else {
      t = hi > lo ? (v - lo) / (hi - lo) : 0.5;
      out.push_back(ramp(kSequential, 5, t));
    }
  }
  return out;
}

std::vector<double> vertex_radius_ratio(const TriangleMesh& mesh) {
  const std::size_t nv = mesh.vertices.size();
  std::vector<double> sum(nv, 0.0);
  std::vector<int> count(nv, 0);
  for (const auto& t : mesh.triangles) {
    if (!check::detail::face_is_valid(t, nv)) continue;
    const double rho = check::radius_ratio(mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]]);
    for (int v : t) {
      sum[v] += rho;
      ++count[v];
    }
  }
  for (std::size_t v = 0; v < nv; ++v) sum[v] = count[v] ? sum[v] / count[v] : 0.0;
  return sum;
}

nlohmann::json to_json(const CurvatureReport& r) {
  return {{"min_per_mm", r.min_per_mm},   {"max_per_mm", r.max_per_mm}, {"mean_per_mm", r.mean_per_mm},
          {"lo_per_mm", r.lo_per_mm},     {"hi_per_mm", r.hi_per_mm},   {"boundary_vertices", r.boundary_vertices}};
}

}  // namespace ctmesh::curvature
