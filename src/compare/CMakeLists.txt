ctmesh_add_library(compare
  compare.cpp
  format.cpp
  terrace.cpp)
target_link_libraries(ctmesh_compare
  PUBLIC ctmesh::core ctmesh::check ctmesh::phantom nlohmann_json::nlohmann_json
  PRIVATE ctmesh::curvature TBB::tbb)
