ctmesh_add_library(pipeline
  reconstruct.cpp)
target_link_libraries(ctmesh_pipeline
  PUBLIC ctmesh::core ctmesh::segment ctmesh::pointcloud ctmesh::mc ctmesh::surface ctmesh::imagefit ctmesh::interp ctmesh::check ctmesh::repair
         nlohmann_json::nlohmann_json)
