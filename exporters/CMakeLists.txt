# Mesh writers, one .h/.cpp pair per format, plus export.{h,cpp} choosing by extension.
ctmesh_add_library(exporters
  detail_write.cpp
  stl.cpp
  ply.cpp
  obj.cpp
  off.cpp
  export.cpp)
target_link_libraries(ctmesh_exporters PUBLIC ctmesh::core)
