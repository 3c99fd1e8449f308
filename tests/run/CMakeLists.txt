ctmesh_add_test(run
  SOURCES run_cli_test.cpp
  LIBS ctmesh::meshio ctmesh::check nlohmann_json::nlohmann_json)
