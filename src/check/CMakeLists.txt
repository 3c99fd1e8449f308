ctmesh_add_library(check
  edge_table.cpp
  measures.cpp
  topology.cpp
  report_json.cpp)
target_link_libraries(ctmesh_check PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE TBB::tbb)
