ctmesh_add_test(exporters SOURCES exporters_test.cpp LIBS ctmesh::exporters ctmesh::meshio OpenMeshCore)
ctmesh_add_test(threemf SOURCES threemf_test.cpp LIBS ctmesh::exporters LibZip::LibZip nlohmann_json::nlohmann_json)
ctmesh_add_test(gltf SOURCES gltf_test.cpp LIBS ctmesh::exporters TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json)
ctmesh_add_test(fe_exporters SOURCES fe_test.cpp LIBS ctmesh::exporters ctmesh::tetmesh)
