ctmesh_add_test(mc SOURCES marching_cubes_test.cpp
  LIBS ctmesh::mc ctmesh::check ctmesh::exporters ctmesh::meshio ctmesh::phantom nlohmann_json::nlohmann_json)
# Throughput benchmark (not a ctest): ctmesh_mc_bench [NX NY NZ] [--repeat N].
add_executable(ctmesh_mc_bench mc_bench.cpp)
target_link_libraries(ctmesh_mc_bench PRIVATE ctmesh::mc ctmesh::test_support TBB::tbb)
ctmesh_set_warnings(ctmesh_mc_bench)
# The McCommand tests run the ctmesh executable.
if(TARGET ctmesh)
  add_dependencies(ctmesh_mc_tests ctmesh)
endif()
