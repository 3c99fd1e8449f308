# Software rasteriser (PNG through OpenCV, private) and SVG histograms for the evaluation pictures.
ctmesh_add_library(render render.cpp)
target_link_libraries(ctmesh_render PUBLIC ctmesh::core nlohmann_json::nlohmann_json PRIVATE ${OpenCV_LIBS})
