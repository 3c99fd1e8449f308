ctmesh_add_test(surface SOURCES surface_test.cpp
  LIBS ctmesh::surface ctmesh::phantom ctmesh::mc ctmesh::pointcloud ctmesh::check)

# Measurements against the analytic truth (not a test: run by hand, prints a Markdown table).
add_executable(ctmesh_surface_bench surface_bench.cpp)
target_link_libraries(ctmesh_surface_bench PRIVATE ctmesh::surface ctmesh::phantom ctmesh::mc ctmesh::pointcloud ctmesh::check ctmesh::io ctmesh::test_support nlohmann_json::nlohmann_json)
ctmesh_set_warnings(ctmesh_surface_bench)
