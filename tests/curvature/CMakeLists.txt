ctmesh_add_test(curvature SOURCES curvature_test.cpp LIBS ctmesh::curvature nlohmann_json::nlohmann_json)
