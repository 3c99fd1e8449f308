ctmesh_add_test(io SOURCES io_test.cpp
  LIBS ctmesh::io ZLIB::ZLIB nlohmann_json::nlohmann_json GDCM::GDCM ${OpenCV_LIBS})
# The CLI tests run `ctmesh info`.
if(TARGET ctmesh)
  add_dependencies(ctmesh_io_tests ctmesh)
endif()
