ctmesh_add_library(smooth
  smooth.cpp)
target_link_libraries(ctmesh_smooth PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE ctmesh::check TBB::tbb)
