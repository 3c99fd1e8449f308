# Self-contained HTML report: generic JSON tables, inline SVG, base64 PNG and a WebGL GLB viewer.
ctmesh_add_library(report report.cpp)
target_link_libraries(ctmesh_report PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE ctmesh::render)
