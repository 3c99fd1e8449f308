ctmesh_add_test(imagefit SOURCES image_fit_test.cpp
  LIBS ctmesh::imagefit ctmesh::check ctmesh::mc ctmesh::phantom TBB::tbb)
