ctmesh_add_test(segment SOURCES segment_test.cpp
  LIBS ctmesh::segment ctmesh::mc ctmesh::io ctmesh::phantom nlohmann_json::nlohmann_json TBB::tbb)
