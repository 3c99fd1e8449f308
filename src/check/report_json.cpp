// JSON forms of the check reports (one place, so the CLI, --report files and the pipeline agree).
#include "check/findings.h"
#include "check/topology.h"

#include <nlohmann/json.hpp>

namespace ctmesh::check {

namespace {
nlohmann::json vec(const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); }
nlohmann::json indices(const std::array<int, 2>& a) {
  nlohmann::json j = nlohmann::json::array();
  for (int i : a)
    if (i >= 0) j.push_back(i);
  return j;
}
}  // namespace

nlohmann::json to_json(const Location& l) {
  return {{"faces", indices(l.faces)}, {"vertices", indices(l.vertices)}, {"position_mm", vec(l.position_mm)}};
}

nlohmann::json to_json(const Finding& f) {
  nlohmann::json ex = nlohmann::json::array();
  for (const auto& l : f.examples) ex.push_back(to_json(l));
  return {{"count", f.count}, {"examples", ex}};
}

nlohmann::json to_json(const Hole& h) {
  return {{"edges", h.edges}, {"perimeter_mm", h.perimeter_mm}, {"first_vertex", h.first_vertex},
          {"position_mm", vec(h.position_mm)}};
}

nlohmann::json to_json(const ComponentInfo& c) {
  return {{"faces", c.faces},
          {"edges", c.edges},
          {"vertices", c.vertices},
          {"euler_characteristic", c.euler_characteristic},
          {"genus", c.genus ? nlohmann::json(*c.genus) : nlohmann::json(nullptr)},
          {"signed_volume_mm3", c.signed_volume_mm3},
          {"area_mm2", c.area_mm2},
          {"boundary_edges", c.boundary_edges},
          {"non_manifold_edges", c.non_manifold_edges},
          {"inconsistent_edges", c.inconsistent_edges},
          {"non_manifold_vertices", c.non_manifold_vertices},
          {"first_face", c.first_face},
          {"closed", c.closed()},
          {"manifold", c.manifold()},
          {"oriented", c.oriented()}};
}

nlohmann::json to_json(const TopologyReport& r) {
  nlohmann::json comps = nlohmann::json::array();
  for (const auto& c : r.component_info) comps.push_back(to_json(c));
  nlohmann::json holes = nlohmann::json::array();
  for (const auto& h : r.holes) holes.push_back(to_json(h));
  return {{"vertices", r.vertex_count},
          {"faces", r.face_count},
          {"edges", r.edge_count},
          {"euler_characteristic", r.euler_characteristic},
          {"closed", r.closed()},
          {"manifold", r.manifold()},
          {"oriented", r.oriented()},
          {"out_of_range_faces", to_json(r.out_of_range_faces)},
          {"repeated_index_faces", to_json(r.repeated_index_faces)},
          {"duplicate_faces", to_json(r.duplicate_faces)},
          {"unreferenced_vertices", to_json(r.unreferenced_vertices)},
          {"boundary_edges", to_json(r.boundary_edges)},
          {"non_manifold_edges", to_json(r.non_manifold_edges)},
          {"inconsistent_edges", to_json(r.inconsistent_edges)},
          {"non_manifold_vertices", to_json(r.non_manifold_vertices)},
          {"holes", holes},
          {"t_junctions", to_json(r.t_junctions)},
          {"component_count", r.components.count},
          {"components", comps}};
}

}  // namespace ctmesh::check

// ---- check_mesh / gate ----
#include "check/check_mesh.h"

#include <iomanip>
#include <sstream>

namespace ctmesh::check {

nlohmann::json to_json(const QualityStats& q) {
  return {{"faces", q.faces},
          {"radius_ratio",
           {{"min", q.radius_ratio_min},
            {"mean", q.radius_ratio_mean},
            {"median", q.radius_ratio_median},
            {"p5", q.radius_ratio_p5},
            {"share_ge_0_9", q.share_radius_ratio_ge_0_9},
            {"share_lt_0_3", q.share_radius_ratio_lt_0_3},
            {"histogram", q.radius_ratio_histogram},
            {"worst_face", q.worst_face},
            {"worst_face_position_mm", vec(q.worst_face_position_mm)}}},
          {"min_angle_deg", q.min_angle_deg},
          {"min_angle_face", q.min_angle_face},
          {"min_angle_position_mm", vec(q.min_angle_position_mm)},
          {"edge_length_mm", {{"min", q.edge_min_mm}, {"mean", q.edge_mean_mm}, {"max", q.edge_max_mm}}},
          {"area_min_mm2", q.area_min_mm2}};
}

nlohmann::json to_json(const CheckReport& r) {
  nlohmann::json j = to_json(r.topology);
  j["non_finite_vertices"] = to_json(r.non_finite_vertices);
  j["duplicate_vertices"] = to_json(r.duplicate_vertices);
  j["degenerate_faces"] = to_json(r.degenerate_faces);
  j["inward_shells"] = to_json(r.inward_shells);
  j["tiny_shells"] = to_json(r.tiny_shells);
  for (std::size_t c = 0; c < r.nesting_depth.size() && c < j["components"].size(); ++c)
    j["components"][c]["nesting_depth"] = r.nesting_depth[c] >= 0 ? nlohmann::json(r.nesting_depth[c]) : nlohmann::json(nullptr);
  j["self_intersections"] = r.self_intersections_checked ? to_json(r.self_intersections) : nlohmann::json(nullptr);
  j["quality"] = to_json(r.quality);
  j["area_mm2"] = r.area_mm2;
  j["volume_mm3"] = r.volume_mm3;
  j["bbox"] = {{"min_mm", vec(r.bbox.min_mm)}, {"max_mm", vec(r.bbox.max_mm)}, {"extent_mm", vec(r.bbox.extent_mm())}};
  j["outward"] = r.outward();
  j["self_intersection_free"] = r.self_intersection_free();
  j["seconds"] = r.seconds;
  return j;
}

nlohmann::json to_json(const GateResult& g) {
  nlohmann::json v = nlohmann::json::array();
  for (const auto& x : g.violations) {
    nlohmann::json where = nlohmann::json::array();
    for (const auto& l : x.where) where.push_back(to_json(l));
    v.push_back({{"rule", x.rule}, {"message", x.message}, {"where", where}});
  }
  return {{"passed", g.passed}, {"profile", to_string(g.profile)}, {"violations", v}};
}

std::string format_report(const CheckReport& r, const GateResult* gate) {
  std::ostringstream s;
  s << std::setprecision(6);
  const TopologyReport& t = r.topology;
  auto row = [&s](const std::string& name, const std::string& value) {
    s << "  " << std::left << std::setw(28) << name << value << "\n";
  };
  auto num = [](double v) {
    std::ostringstream o;
    o << std::setprecision(6) << v;
    return o.str();
  };
  auto finding = [&](const std::string& name, const Finding& f) {
    std::string v = std::to_string(f.count);
    if (!f.examples.empty()) {
      const Location& l = f.examples.front();
      v += "   e.g.";
      if (l.faces[0] >= 0) v += " face " + std::to_string(l.faces[0]);
      if (l.faces[1] >= 0) v += "/" + std::to_string(l.faces[1]);
      if (l.vertices[0] >= 0) v += " vertex " + std::to_string(l.vertices[0]);
      if (l.vertices[1] >= 0) v += "/" + std::to_string(l.vertices[1]);
      v += " at (" + num(l.position_mm.x()) + ", " + num(l.position_mm.y()) + ", " + num(l.position_mm.z()) + ") mm";
    }
    row(name, v);
  };
  s << "mesh\n";
  row("vertices / faces / edges", std::to_string(t.vertex_count) + " / " + std::to_string(t.face_count) + " / " +
                                      std::to_string(t.edge_count));
  row("components", std::to_string(t.components.count));
  row("euler characteristic", std::to_string(t.euler_characteristic));
  const Eigen::Vector3d e = r.bbox.extent_mm();
  row("bounding box", num(e.x()) + " x " + num(e.y()) + " x " + num(e.z()) + " mm");
  row("area", num(r.area_mm2) + " mm2");
  row("volume", num(r.volume_mm3) + " mm3");
  s << "checks\n";
  finding("non-finite vertices", r.non_finite_vertices);
  finding("out-of-range faces", t.out_of_range_faces);
  finding("repeated-index faces", t.repeated_index_faces);
  finding("duplicate faces", t.duplicate_faces);
  finding("duplicate vertices", r.duplicate_vertices);
  finding("unreferenced vertices", t.unreferenced_vertices);
  finding("boundary edges", t.boundary_edges);
  row("holes", std::to_string(t.holes.size()));
  finding("t-junctions", t.t_junctions);
  finding("non-manifold edges", t.non_manifold_edges);
  finding("non-manifold vertices", t.non_manifold_vertices);
  finding("inconsistent edges", t.inconsistent_edges);
  finding("inward shells", r.inward_shells);
  finding("tiny shells", r.tiny_shells);
  finding("degenerate faces", r.degenerate_faces);
  if (r.self_intersections_checked) {
    finding("self-intersecting pairs", r.self_intersections.intersecting_pairs);
    finding("near folds", r.self_intersections.near_folds);
    finding("near contacts", r.self_intersections.near_contacts);
  } else {
    row("self-intersecting pairs", "not checked");
  }
  s << "components\n";
  const std::size_t shown = std::min<std::size_t>(t.component_info.size(), 10);
  for (std::size_t c = 0; c < shown; ++c) {
    const auto& ci = t.component_info[c];
    row("  #" + std::to_string(c), "F " + std::to_string(ci.faces) + ", chi " + std::to_string(ci.euler_characteristic) +
                                       ", genus " + (ci.genus ? std::to_string(*ci.genus) : std::string("-")) +
                                       ", volume " + num(ci.signed_volume_mm3) + " mm3");
  }
  if (t.component_info.size() > shown) row("  ...", std::to_string(t.component_info.size() - shown) + " more");
  const QualityStats& q = r.quality;
  s << "quality\n";
  row("radius ratio min/p5/mean", num(q.radius_ratio_min) + " / " + num(q.radius_ratio_p5) + " / " + num(q.radius_ratio_mean));
  std::string hist;
  for (std::size_t b = 0; b < q.radius_ratio_histogram.size(); ++b) hist += (b ? " " : "") + std::to_string(q.radius_ratio_histogram[b]);
  row("radius ratio histogram", hist);
  row("minimum angle", num(q.min_angle_deg) + " deg");
  row("edge length min/mean/max", num(q.edge_min_mm) + " / " + num(q.edge_mean_mm) + " / " + num(q.edge_max_mm) + " mm");
  row("time", num(r.seconds) + " s");
  if (gate) {
    s << "gate (" << to_string(gate->profile) << "): " << (gate->passed ? "PASSED" : "FAILED") << "\n";
    for (const auto& v : gate->violations) {
      s << "  FAIL " << v.rule << ": " << v.message;
      if (!v.where.empty()) {
        const auto& l = v.where.front();
        s << " (first at face " << l.faces[0] << ", (" << num(l.position_mm.x()) << ", " << num(l.position_mm.y()) << ", "
          << num(l.position_mm.z()) << ") mm)";
      }
      s << "\n";
    }
  }
  return s.str();
}

}  // namespace ctmesh::check
