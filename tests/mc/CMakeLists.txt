ctmesh_add_test(mc SOURCES marching_cubes_test.cpp LIBS ctmesh::mc ctmesh::check ctmesh::exporters)
