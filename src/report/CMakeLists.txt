# Self-contained HTML report: generic JSON tables, inline SVG, base64 PNG and a WebGL GLB viewer;
# mesh_report() gathers the pictures of one mesh from curvature, check, render and exporters.
ctmesh_add_library(report report.cpp mesh_report.cpp)
target_link_libraries(ctmesh_report PUBLIC ctmesh::core nlohmann_json::nlohmann_json
  PRIVATE ctmesh::render ctmesh::curvature ctmesh::check ctmesh::exporters)
