ctmesh_add_test(pipeline SOURCES reconstruct_test.cpp LIBS ctmesh::pipeline ctmesh::phantom ctmesh::io ctmesh::compare)

# End-to-end speed figures (not a ctest): ctmesh_reconstruct_bench [phantom] [headsq] [totalseg] [lidc2].
add_executable(ctmesh_reconstruct_bench reconstruct_bench.cpp)
target_link_libraries(ctmesh_reconstruct_bench PRIVATE ctmesh::pipeline ctmesh::phantom ctmesh::io ctmesh::exporters ctmesh::check ctmesh::test_support)
ctmesh_set_warnings(ctmesh_reconstruct_bench)
