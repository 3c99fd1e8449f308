ctmesh_add_test(render SOURCES render_test.cpp LIBS ctmesh::render ${OpenCV_LIBS})
