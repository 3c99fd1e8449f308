ctmesh_add_test(meshio SOURCES read_mesh_test.cpp LIBS ctmesh::meshio)
