ctmesh_add_library(io
  io_detail.cpp
  read_nrrd.cpp
  read_volume.cpp
  write_nrrd.cpp)
target_link_libraries(ctmesh_io PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE ZLIB::ZLIB)
