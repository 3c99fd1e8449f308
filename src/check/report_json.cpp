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
          {"component_count", r.components.count},
          {"components", comps}};
}

}  // namespace ctmesh::check
