ctmesh_add_test(pointcloud SOURCES pointcloud_test.cpp blur_test.cpp height_fit_test.cpp LIBS ctmesh::pointcloud TBB::tbb)

# Accuracy benchmark on the analytic phantoms (run by hand; not part of ctest).
if(TARGET ctmesh_phantom AND TARGET ctmesh_segment)
  add_executable(ctmesh_pointcloud_bench pointcloud_bench.cpp)
  target_link_libraries(ctmesh_pointcloud_bench PRIVATE ctmesh::pointcloud ctmesh::phantom ctmesh::segment ctmesh::test_support)
  ctmesh_set_warnings(ctmesh_pointcloud_bench)
endif()
