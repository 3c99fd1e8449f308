ctmesh_add_library(tetmesh tetrahedralize.cpp second_order.cpp materials.cpp)
# TetGen (AGPL) is linked by this target only.
target_link_libraries(ctmesh_tetmesh PUBLIC ctmesh::core ctmesh::exporters
                      PRIVATE ctmesh::check TetGen::TetGen nlohmann_json::nlohmann_json)
