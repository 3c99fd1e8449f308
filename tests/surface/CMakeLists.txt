ctmesh_add_test(surface SOURCES surface_test.cpp LIBS ctmesh::surface)
