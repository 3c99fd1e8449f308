ctmesh_add_library(repair
  hole_filling.cpp
  local_check.cpp
  repair.cpp)
target_link_libraries(ctmesh_repair PUBLIC ctmesh::core ctmesh::check nlohmann_json::nlohmann_json)
