ctmesh_add_test(pointcloud SOURCES pointcloud_test.cpp LIBS ctmesh::pointcloud TBB::tbb)
