ctmesh_add_test(io SOURCES io_test.cpp LIBS ctmesh::io ZLIB::ZLIB nlohmann_json::nlohmann_json)
