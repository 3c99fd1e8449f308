ctmesh_add_library(segment
  chan_vese.cpp
  components.cpp
  distance.cpp
  segment.cpp)
target_link_libraries(ctmesh_segment
  PUBLIC ctmesh::core nlohmann_json::nlohmann_json
  PRIVATE ${OpenCV_LIBS} TBB::tbb)
