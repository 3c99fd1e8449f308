ctmesh_add_test(core SOURCES volume_test.cpp atomic_file_test.cpp progress_test.cpp LIBS ctmesh::core)
