ctmesh_add_test(tetmesh SOURCES tetrahedralize_test.cpp reconstructions_test.cpp tetra_cli_test.cpp
                LIBS ctmesh::tetmesh ctmesh::check ctmesh::pipeline ctmesh::phantom ctmesh::io ctmesh::exporters)
# The CLI tests run the ctmesh executable.
if(TARGET ctmesh)
  add_dependencies(ctmesh_tetmesh_tests ctmesh)
endif()
