ctmesh_add_test(pipeline SOURCES reconstruct_test.cpp LIBS ctmesh::pipeline ctmesh::phantom)
