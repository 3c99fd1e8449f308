ctmesh_add_library(check
  edge_table.cpp
  measures.cpp
  topology.cpp
  predicates.cpp
  aabb_tree.cpp
  self_intersections.cpp
  check_mesh.cpp
  gate.cpp
  report_json.cpp)
target_link_libraries(ctmesh_check PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE TBB::tbb)
# Error-free transformations need every operation rounded on its own (no fused multiply-add).
set_source_files_properties(predicates.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
