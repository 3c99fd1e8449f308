ctmesh_add_test(phantom SOURCES phantom_test.cpp LIBS ctmesh::phantom ctmesh::io TBB::tbb)
