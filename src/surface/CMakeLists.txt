ctmesh_add_library(surface
  point_index.cpp
  spherical_cover.cpp
  dual_mesh.cpp
  optimize.cpp
  reconstruct_surface.cpp)
target_link_libraries(ctmesh_surface PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE ctmesh::pointcloud ctmesh::check TBB::tbb)
