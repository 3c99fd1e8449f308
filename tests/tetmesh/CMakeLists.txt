ctmesh_add_test(tetmesh SOURCES tetrahedralize_test.cpp LIBS ctmesh::tetmesh ctmesh::check)
