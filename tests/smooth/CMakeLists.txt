ctmesh_add_test(smooth SOURCES smooth_test.cpp
  LIBS ctmesh::smooth ctmesh::check ctmesh::exporters ctmesh::meshio nlohmann_json::nlohmann_json)
# The SmoothCommand tests run the ctmesh executable.
if(TARGET ctmesh)
  add_dependencies(ctmesh_smooth_tests ctmesh)
endif()
