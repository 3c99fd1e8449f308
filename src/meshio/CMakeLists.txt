# Mesh readers (STL, PLY, OBJ, OFF).
ctmesh_add_library(meshio read_mesh.cpp)
target_link_libraries(ctmesh_meshio PUBLIC ctmesh::core)
