ctmesh_add_test(check
  SOURCES measures_topology_test.cpp predicates_test.cpp check_mesh_test.cpp shapes.cpp defects.cpp
  LIBS ctmesh::check)
