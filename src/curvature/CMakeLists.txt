ctmesh_add_library(curvature curvature.cpp)
target_link_libraries(ctmesh_curvature PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE ctmesh::check)
