ctmesh_add_library(pointcloud
  bilateral.cpp
  blur.cpp
  contours.cpp
  height_fit.cpp
  knn.cpp
  normals.cpp)
target_link_libraries(ctmesh_pointcloud
  PUBLIC ctmesh::core nlohmann_json::nlohmann_json
  PRIVATE nanoflann::nanoflann TBB::tbb)
