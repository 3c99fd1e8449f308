ctmesh_add_library(io
  io_detail.cpp
  read_dicom.cpp
  read_image_stack.cpp
  read_metaimage.cpp
  read_nifti.cpp
  read_nrrd.cpp
  read_volume.cpp
  volume_summary.cpp
  write_nrrd.cpp)
target_link_libraries(ctmesh_io PUBLIC ctmesh::core nlohmann_json::nlohmann_json
  PRIVATE ZLIB::ZLIB GDCM::GDCM ${OpenCV_LIBS})
