ctmesh_add_test(check SOURCES measures_topology_test.cpp shapes.cpp LIBS ctmesh::check)
