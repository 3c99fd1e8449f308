ctmesh_add_library(interp resample_slices.cpp)
target_link_libraries(ctmesh_interp
  PUBLIC ctmesh::core nlohmann_json::nlohmann_json
  PRIVATE TBB::tbb)
