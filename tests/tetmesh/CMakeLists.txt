ctmesh_add_test(tetmesh SOURCES tetrahedralize_test.cpp reconstructions_test.cpp tetra_cli_test.cpp
                LIBS ctmesh::tetmesh ctmesh::check ctmesh::pipeline ctmesh::phantom ctmesh::io ctmesh::exporters
                COST 1000)  # TetgenOnRealVolumes.Lidc2Chest is the longest test (skipped under the sanitizers)
# The CLI tests run the ctmesh executable.
if(TARGET ctmesh)
  add_dependencies(ctmesh_tetmesh_tests ctmesh)
endif()
# Speed benchmark (not a ctest): ctmesh_tetmesh_bench [--surface FILE] [--scale S] [--order 2] ...
add_executable(ctmesh_tetmesh_bench tetmesh_bench.cpp)
target_link_libraries(ctmesh_tetmesh_bench PRIVATE ctmesh::tetmesh ctmesh::check ctmesh::pipeline ctmesh::phantom ctmesh::test_support
                      ctmesh::meshio ctmesh::exporters)
target_compile_definitions(ctmesh_tetmesh_bench PRIVATE CTMESH_BENCH_CACHE_DIR="${PROJECT_BINARY_DIR}/bench_cache")
ctmesh_set_warnings(ctmesh_tetmesh_bench)
