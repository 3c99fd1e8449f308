ctmesh_add_test(exporters SOURCES exporters_test.cpp LIBS ctmesh::exporters ctmesh::meshio OpenMeshCore)
# threemf/gltf: io + mc only for the real-data tests (head CT skull from ../shared/data).
ctmesh_add_test(threemf SOURCES threemf_test.cpp LIBS ctmesh::exporters ctmesh::io ctmesh::mc LibZip::LibZip nlohmann_json::nlohmann_json)
# Optional: the 3MF Consortium's reference reader (Debian lib3mf-dev 1.8) as one more consumer.
find_path(CTMESH_LIB3MF_INCLUDE_DIR Model/COM/NMR_DLLInterfaces.h PATH_SUFFIXES lib3mf)
find_library(CTMESH_LIB3MF_LIBRARY NAMES 3MF)
if(CTMESH_LIB3MF_INCLUDE_DIR AND CTMESH_LIB3MF_LIBRARY)
  target_include_directories(ctmesh_threemf_tests SYSTEM PRIVATE ${CTMESH_LIB3MF_INCLUDE_DIR})
  target_link_libraries(ctmesh_threemf_tests PRIVATE ${CTMESH_LIB3MF_LIBRARY})
  target_compile_definitions(ctmesh_threemf_tests PRIVATE CTMESH_HAVE_LIB3MF)
endif()
ctmesh_add_test(gltf SOURCES gltf_test.cpp LIBS ctmesh::exporters ctmesh::curvature ctmesh::io ctmesh::mc TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json)
ctmesh_add_test(fe_exporters SOURCES fe_test.cpp LIBS ctmesh::exporters ctmesh::tetmesh)
# The CalculiX cylinder test runs the ctmesh executable (phantom, reconstruct, tetra).
if(TARGET ctmesh)
  add_dependencies(ctmesh_fe_exporters_tests ctmesh)
endif()
# export_mesh(): gate, float32 check, colours, `ctmesh export`, admesh / prusa-slicer on phantoms and real volumes.
ctmesh_add_test(export SOURCES export_mesh_test.cpp
  LIBS ctmesh::exporters ctmesh::curvature ctmesh::meshio ctmesh::io ctmesh::mc ctmesh::phantom TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json)
