# Mesh writers, one .h/.cpp pair per format, plus export.{h,cpp} choosing by extension.
ctmesh_add_library(exporters
  detail_write.cpp
  stl.cpp
  ply.cpp
  obj.cpp
  off.cpp
  export.cpp
  fe_common.cpp
  inp.cpp
  vtu.cpp
  msh.cpp
  export_tets.cpp
  threemf.cpp
  gltf.cpp)
# export_mesh() gates with check/ (ExportReport carries the GateResult).
target_link_libraries(ctmesh_exporters PUBLIC ctmesh::core ctmesh::check)
# 3MF (threemf.cpp) and glTF (gltf.cpp): libzip and tinygltf stay private; the report headers need json_fwd.
target_link_libraries(ctmesh_exporters PUBLIC nlohmann_json::nlohmann_json PRIVATE LibZip::LibZip TinyGLTF::TinyGLTF)
