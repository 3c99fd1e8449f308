ctmesh_add_test(repair
  SOURCES repair_test.cpp ../check/defects.cpp
  LIBS ctmesh::repair ctmesh::check ctmesh::meshio ctmesh::mc)
target_include_directories(ctmesh_repair_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../check)
