ctmesh_add_library(core
  atomic_file.cpp
  child_process.cpp
  errors.cpp
  memory.cpp
  mesh.cpp
  progress.cpp
  signals.cpp
  tet_mesh.cpp
  volume.cpp
  xml.cpp)
target_link_libraries(ctmesh_core PUBLIC Eigen3::Eigen OpenMeshCore)
