# Marching-cubes reference surface (ALGORITHMS §11.1).
ctmesh_add_library(mc marching_cubes.cpp)
target_link_libraries(ctmesh_mc PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE ctmesh::check ctmesh::segment TBB::tbb)
