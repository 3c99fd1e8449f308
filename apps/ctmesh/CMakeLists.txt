add_executable(ctmesh
  main.cpp
  cli.cpp
  cmd_version.cpp
  cmd_check.cpp
  cmd_mc.cpp
  cmd_info.cpp
  cmd_phantom.cpp
  cmd_reconstruct.cpp
  reconstruct_options.cpp
  cmd_tetra.cpp
  cmd_run.cpp
  cmd_report.cpp
  cmd_smooth.cpp
  cmd_compare.cpp
  cmd_repair.cpp
  cmd_export.cpp
)
target_compile_features(ctmesh PRIVATE cxx_std_17)
target_compile_definitions(ctmesh PRIVATE CTMESH_VERSION="${PROJECT_VERSION}")
target_include_directories(ctmesh PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(ctmesh PRIVATE ctmesh::core CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(ctmesh PRIVATE ctmesh::io)
target_link_libraries(ctmesh PRIVATE ctmesh::phantom)
target_link_libraries(ctmesh PRIVATE ctmesh::pipeline ctmesh::exporters)
target_link_libraries(ctmesh PRIVATE ctmesh::tetmesh ctmesh::check ctmesh::meshio)
target_link_libraries(ctmesh PRIVATE ctmesh::mc)
target_link_libraries(ctmesh PRIVATE ctmesh::smooth ctmesh::compare)
target_link_libraries(ctmesh PRIVATE ctmesh::repair)
target_link_libraries(ctmesh PRIVATE ctmesh::curvature)
ctmesh_set_warnings(ctmesh)
target_link_libraries(ctmesh PRIVATE ctmesh::report)
