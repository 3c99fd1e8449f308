ctmesh_add_test(check
  SOURCES measures_topology_test.cpp predicates_test.cpp predicates_equivalence_test.cpp check_mesh_test.cpp check_cli_test.cpp defects.cpp
  LIBS ctmesh::check ctmesh::meshio)
# The reference predicates in this test rely on separately rounded operations, like
# src/check/predicates.cpp.
set_source_files_properties(predicates_equivalence_test.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")

# Benchmark, not registered with ctest: ctmesh_check_bench [frequency] [repeats].
add_executable(ctmesh_check_bench check_bench.cpp)
target_link_libraries(ctmesh_check_bench PRIVATE ctmesh::check ctmesh::test_support)
ctmesh_set_warnings(ctmesh_check_bench)
