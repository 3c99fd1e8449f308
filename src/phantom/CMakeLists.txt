ctmesh_add_library(phantom
  shape.cpp
  ellipsoid_distance.cpp
  measure.cpp
  phantom.cpp)
target_link_libraries(ctmesh_phantom PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE TBB::tbb)
