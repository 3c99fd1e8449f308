ctmesh_add_test(interp SOURCES resample_slices_test.cpp slice_interp_pipeline_test.cpp
  LIBS ctmesh::interp ctmesh::pipeline ctmesh::phantom ctmesh::mc ctmesh::compare nlohmann_json::nlohmann_json)
