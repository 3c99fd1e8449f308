ctmesh_add_library(surface
  point_index.cpp
  spherical_cover.cpp)
target_link_libraries(ctmesh_surface PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE nanoflann::nanoflann TBB::tbb)
