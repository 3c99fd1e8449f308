ctmesh_add_library(imagefit
  image_fit.cpp)
target_link_libraries(ctmesh_imagefit
  PUBLIC ctmesh::core nlohmann_json::nlohmann_json
  PRIVATE ctmesh::check ctmesh::pointcloud TBB::tbb)
