ctmesh_add_test(io SOURCES io_test.cpp
  LIBS ctmesh::io ZLIB::ZLIB nlohmann_json::nlohmann_json GDCM::GDCM ${OpenCV_LIBS})
# The CliInfo tests run the ctmesh executable of this build (built by the default
# target; they skip when it is absent). No add_dependencies: building this runner
# alone must not rebuild every stage that the executable links.
