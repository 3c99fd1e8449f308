ctmesh_add_test(compare SOURCES compare_test.cpp
  LIBS ctmesh::compare ctmesh::check ctmesh::phantom ctmesh::mc ctmesh::exporters nlohmann_json::nlohmann_json)
# The CompareCommand tests run the ctmesh executable.
if(TARGET ctmesh)
  add_dependencies(ctmesh_compare_tests ctmesh)
endif()
# Benchmark (not a ctest): ctmesh_compare_bench [TRIANGLES] — compare on two ~1 M-triangle meshes.
add_executable(ctmesh_compare_bench compare_bench.cpp)
target_link_libraries(ctmesh_compare_bench PRIVATE ctmesh::compare ctmesh::test_support TBB::tbb)
ctmesh_set_warnings(ctmesh_compare_bench)
