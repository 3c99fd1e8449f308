ctmesh_add_test(repair
  SOURCES repair_test.cpp local_check_test.cpp ../check/defects.cpp
  LIBS ctmesh::repair ctmesh::check ctmesh::meshio ctmesh::mc)
target_include_directories(ctmesh_repair_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../check)

# Benchmark (not a ctest): ctmesh_repair_bench MESH [--cli] [--threads N] [--repeat N] [-o OUT] —
# repair_mesh() on a mesh file with the pipeline's parameters (or ctmesh repair's), timed.
add_executable(ctmesh_repair_bench repair_bench.cpp)
target_link_libraries(ctmesh_repair_bench PRIVATE ctmesh::repair ctmesh::check ctmesh::meshio ctmesh::exporters
  ctmesh::test_support TBB::tbb)
ctmesh_set_warnings(ctmesh_repair_bench)
