// JSON, Markdown and CSV output of compare.h.
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>

#include "compare/compare.h"

namespace ctmesh::compare {

namespace {

std::string num(double v, int decimals) {
  if (!std::isfinite(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string percent(double ratio_minus_one) {
  if (!std::isfinite(ratio_minus_one)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%+.2f %%", 100.0 * ratio_minus_one);
  return buf;
}

std::string csv_escape(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string o = "\"";
  for (char c : s) o += c == '"' ? std::string("\"\"") : std::string(1, c);
  return o + "\"";
}

const MeshComparison* reference_row(const CompareReport& r) {
  for (const auto& row : r.rows)
    if (row.is_reference) return &row;
  return nullptr;
}

double change(double v, double ref) { return ref != 0.0 ? v / ref - 1.0 : std::nan(""); }

}  // namespace

nlohmann::json to_json(const CompareParams& p) {
  return {{"samples_per_mm2", p.samples_per_mm2},
          {"include_vertices", p.include_vertices},
          {"seed", p.seed},
          {"symmetric", p.symmetric},
          {"radius_ratio_bins", p.radius_ratio_bins},
          {"distance", "exact point-to-triangle (Ericson 2005), AABB tree"},
          {"statistics", "max over vertices and area samples; mean and RMS over area samples"}};
}

nlohmann::json to_json(const DistanceStats& s) {
  return {{"max_mm", s.max_mm},         {"mean_mm", s.mean_mm}, {"rms_mm", s.rms_mm},
          {"area_samples", s.area_samples}, {"vertex_samples", s.vertex_samples}, {"seconds", s.seconds}};
}

nlohmann::json to_json(const TruthStats& s) {
  return {{"mean_mm", s.mean_mm},
          {"rms_mm", s.rms_mm},
          {"max_mm", s.max_mm},
          {"mean_signed_mm", s.mean_signed_mm},
          {"normal_rms_deg", s.normal_rms_deg},
          {"normal_max_deg", s.normal_max_deg},
          {"area_samples", s.area_samples},
          {"vertex_samples", s.vertex_samples},
          {"seconds", s.seconds}};
}

nlohmann::json to_json(const MeshSummary& s) {
  const Eigen::Vector3d e = s.bbox.extent_mm();
  nlohmann::json j = {{"vertices", s.vertices},
                      {"faces", s.faces},
                      {"edges", s.edges},
                      {"euler_characteristic", s.euler_characteristic},
                      {"components", s.components},
                      {"closed", s.closed},
                      {"manifold", s.manifold},
                      {"oriented", s.oriented},
                      {"bbox_min_mm", {s.bbox.min_mm.x(), s.bbox.min_mm.y(), s.bbox.min_mm.z()}},
                      {"bbox_max_mm", {s.bbox.max_mm.x(), s.bbox.max_mm.y(), s.bbox.max_mm.z()}},
                      {"bbox_extent_mm", {e.x(), e.y(), e.z()}},
                      {"area_mm2", s.area_mm2},
                      {"volume_mm3", s.volume_mm3},
                      {"quality", check::to_json(s.quality)}};
  j["genus"] = s.genus ? nlohmann::json(*s.genus) : nlohmann::json(nullptr);
  return j;
}

nlohmann::json to_json(const CompareReport& r) {
  nlohmann::json j;
  j["params"] = to_json(r.params);
  j["reference"] = r.reference_name.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.reference_name);
  if (!r.truth_name.empty())
    j["truth"] = {{"name", r.truth_name}, {"volume_mm3", r.truth_volume_mm3}, {"area_mm2", r.truth_area_mm2}};
  else
    j["truth"] = nullptr;
  const MeshComparison* ref = reference_row(r);
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& row : r.rows) {
    nlohmann::json m = {{"name", row.name}, {"is_reference", row.is_reference}, {"summary", to_json(row.summary)},
                        {"seconds", row.seconds}};
    if (ref && !row.is_reference) {
      m["volume_change_vs_reference"] = change(row.summary.volume_mm3, ref->summary.volume_mm3);
      m["area_change_vs_reference"] = change(row.summary.area_mm2, ref->summary.area_mm2);
    }
    if (!r.truth_name.empty()) {
      m["volume_change_vs_truth"] = change(row.summary.volume_mm3, r.truth_volume_mm3);
      m["area_change_vs_truth"] = change(row.summary.area_mm2, r.truth_area_mm2);
    }
    if (row.to_reference) m["to_reference"] = to_json(*row.to_reference);
    if (row.from_reference) m["from_reference"] = to_json(*row.from_reference);
    if (row.symmetric_mm) m["symmetric_hausdorff_mm"] = *row.symmetric_mm;
    if (row.truth) m["to_truth"] = to_json(*row.truth);
    rows.push_back(std::move(m));
  }
  j["meshes"] = std::move(rows);
  j["seconds"] = r.seconds;
  return j;
}

std::string format_markdown(const CompareReport& r) {
  std::ostringstream o;
  const MeshComparison* ref = reference_row(r);
  const bool truth = !r.truth_name.empty();
  o << "**Table 1 — meshes.** Reference: " << (ref ? ref->name : std::string("none"));
  if (truth) o << "; truth: " << r.truth_name << ", volume " << num(r.truth_volume_mm3, 1) << " mm³, area "
               << num(r.truth_area_mm2, 1) << " mm²";
  o << ".\n\n| mesh | V | F | χ | comp. | genus | bounding box Δx × Δy × Δz (mm) | area (mm²) | ΔA vs ref | volume (mm³) | ΔV vs ref |"
    << (truth ? " ΔV vs truth |" : "") << "\n|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|" << (truth ? "---:|" : "")
    << "\n";
  for (const auto& row : r.rows) {
    const auto& s = row.summary;
    const Eigen::Vector3d e = s.bbox.extent_mm();
    o << "| " << row.name << (row.is_reference ? " (ref)" : "") << " | " << s.vertices << " | " << s.faces << " | "
      << s.euler_characteristic << " | " << s.components << " | " << (s.genus ? std::to_string(*s.genus) : "—") << " | "
      << num(e.x(), 2) << " × " << num(e.y(), 2) << " × " << num(e.z(), 2) << " | " << num(s.area_mm2, 1) << " | "
      << (ref && !row.is_reference ? percent(change(s.area_mm2, ref->summary.area_mm2)) : "—") << " | "
      << num(s.volume_mm3, 1) << " | "
      << (ref && !row.is_reference ? percent(change(s.volume_mm3, ref->summary.volume_mm3)) : "—") << " |";
    if (truth) o << " " << percent(change(s.volume_mm3, r.truth_volume_mm3)) << " |";
    o << "\n";
  }
  if (ref) {
    o << "\n**Table 2 — distances to the reference (mm).** S = the mesh, R = " << ref->name
      << "; one-sided d(S→R) and d(R→S), symmetric H = max of both maxima.\n\n"
      << "| mesh | d(S→R) max | d(S→R) mean | d(S→R) RMS | d(R→S) max | d(R→S) mean | d(R→S) RMS | H | samples S (area + vertices) |\n"
      << "|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    for (const auto& row : r.rows) {
      if (row.is_reference || !row.to_reference) continue;
      const auto& d = *row.to_reference;
      o << "| " << row.name << " | " << num(d.max_mm, 4) << " | " << num(d.mean_mm, 4) << " | " << num(d.rms_mm, 4) << " | ";
      if (row.from_reference) {
        const auto& b = *row.from_reference;
        o << num(b.max_mm, 4) << " | " << num(b.mean_mm, 4) << " | " << num(b.rms_mm, 4) << " | " << num(*row.symmetric_mm, 4);
      } else {
        o << "— | — | — | —";
      }
      o << " | " << d.area_samples << " + " << d.vertex_samples << " |\n";
    }
  }
  if (truth) {
    o << "\n**Table 2b — distance to the true surface (mm) and normal error.** Signed: negative = inside the truth.\n\n"
      << "| mesh | mean | RMS | max | mean signed | normal RMS (°) | normal max (°) | samples (area + vertices) |\n"
      << "|---|---:|---:|---:|---:|---:|---:|---:|\n";
    for (const auto& row : r.rows) {
      if (!row.truth) continue;
      const auto& t = *row.truth;
      o << "| " << row.name << (row.is_reference ? " (ref)" : "") << " | " << num(t.mean_mm, 4) << " | " << num(t.rms_mm, 4)
        << " | " << num(t.max_mm, 4) << " | " << num(t.mean_signed_mm, 4) << " | " << num(t.normal_rms_deg, 2) << " | "
        << num(t.normal_max_deg, 2) << " | " << t.area_samples << " + " << t.vertex_samples << " |\n";
    }
  }
  o << "\n**Table 3 — triangle quality (radius ratio ρ = 2 r_in / r_circ).**\n\n"
    << "| mesh | ρ mean | ρ median | ρ min | ρ ≥ 0.9 | ρ < 0.3 | min angle (°) |\n|---|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& row : r.rows) {
    const auto& q = row.summary.quality;
    o << "| " << row.name << (row.is_reference ? " (ref)" : "") << " | " << num(q.radius_ratio_mean, 4) << " | "
      << num(q.radius_ratio_median, 4) << " | " << num(q.radius_ratio_min, 4) << " | "
      << num(100.0 * q.share_radius_ratio_ge_0_9, 1) << " % | " << num(100.0 * q.share_radius_ratio_lt_0_3, 1) << " % | "
      << num(q.min_angle_deg, 2) << " |\n";
  }
  o << "\nSampling: " << num(r.params.samples_per_mm2, 3) << " area-uniform samples per mm² (stratified per triangle, seed "
    << r.params.seed << ")" << (r.params.include_vertices ? " plus every vertex" : "")
    << "; max over all samples, mean and RMS over the area samples; exact point-to-triangle distances.\n";
  return o.str();
}

std::string format_csv(const CompareReport& r) {
  std::ostringstream o;
  const MeshComparison* ref = reference_row(r);
  o << "mesh,is_reference,vertices,faces,euler,components,genus,closed,bbox_dx_mm,bbox_dy_mm,bbox_dz_mm,area_mm2,"
       "volume_mm3,area_change_vs_ref,volume_change_vs_ref,volume_change_vs_truth,"
       "to_ref_max_mm,to_ref_mean_mm,to_ref_rms_mm,from_ref_max_mm,from_ref_mean_mm,from_ref_rms_mm,symmetric_mm,"
       "area_samples,vertex_samples,truth_mean_mm,truth_rms_mm,truth_max_mm,truth_mean_signed_mm,normal_rms_deg,"
       "rr_mean,rr_median,rr_min,rr_share_ge_0_9,rr_share_lt_0_3\n";
  auto g = [](double v) {
    std::ostringstream s;
    s.precision(10);
    s << v;
    return s.str();
  };
  for (const auto& row : r.rows) {
    const auto& s = row.summary;
    const Eigen::Vector3d e = s.bbox.extent_mm();
    o << csv_escape(row.name) << ',' << (row.is_reference ? 1 : 0) << ',' << s.vertices << ',' << s.faces << ','
      << s.euler_characteristic << ',' << s.components << ',' << (s.genus ? std::to_string(*s.genus) : "") << ','
      << (s.closed ? 1 : 0) << ',' << g(e.x()) << ',' << g(e.y()) << ',' << g(e.z()) << ',' << g(s.area_mm2) << ','
      << g(s.volume_mm3) << ',';
    if (ref && !row.is_reference)
      o << g(change(s.area_mm2, ref->summary.area_mm2)) << ',' << g(change(s.volume_mm3, ref->summary.volume_mm3));
    else
      o << ',';
    o << ',' << (r.truth_name.empty() ? "" : g(change(s.volume_mm3, r.truth_volume_mm3))) << ',';
    if (row.to_reference)
      o << g(row.to_reference->max_mm) << ',' << g(row.to_reference->mean_mm) << ',' << g(row.to_reference->rms_mm);
    else
      o << ",,";
    o << ',';
    if (row.from_reference)
      o << g(row.from_reference->max_mm) << ',' << g(row.from_reference->mean_mm) << ',' << g(row.from_reference->rms_mm)
        << ',' << g(*row.symmetric_mm);
    else
      o << ",,,";
    o << ',';
    const std::size_t as = row.to_reference ? row.to_reference->area_samples : (row.truth ? row.truth->area_samples : 0);
    const std::size_t vs = row.to_reference ? row.to_reference->vertex_samples : (row.truth ? row.truth->vertex_samples : 0);
    o << as << ',' << vs << ',';
    if (row.truth)
      o << g(row.truth->mean_mm) << ',' << g(row.truth->rms_mm) << ',' << g(row.truth->max_mm) << ','
        << g(row.truth->mean_signed_mm) << ',' << g(row.truth->normal_rms_deg);
    else
      o << ",,,,";
    const auto& q = s.quality;
    o << ',' << g(q.radius_ratio_mean) << ',' << g(q.radius_ratio_median) << ',' << g(q.radius_ratio_min) << ','
      << g(q.share_radius_ratio_ge_0_9) << ',' << g(q.share_radius_ratio_lt_0_3) << '\n';
  }
  return o.str();
}

}  // namespace ctmesh::compare
