ctmesh_add_test(imagefit SOURCES image_fit_test.cpp
  LIBS ctmesh::imagefit ctmesh::check ctmesh::mc ctmesh::phantom ctmesh::io ctmesh::test_support TBB::tbb)

# Stage H0 alone on a given surface (not a ctest): ctmesh_image_fit_bench VOLUME MESH SIGMA SIGMA_AXIAL THRESHOLD.
add_executable(ctmesh_image_fit_bench image_fit_bench.cpp)
target_link_libraries(ctmesh_image_fit_bench PRIVATE ctmesh::imagefit ctmesh::io ctmesh::meshio ctmesh::exporters)
ctmesh_set_warnings(ctmesh_image_fit_bench)
