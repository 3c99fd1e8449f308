ctmesh_add_library(pointcloud
  contours.cpp
  knn.cpp)
target_link_libraries(ctmesh_pointcloud
  PUBLIC ctmesh::core nlohmann_json::nlohmann_json
  PRIVATE nanoflann::nanoflann TBB::tbb)
