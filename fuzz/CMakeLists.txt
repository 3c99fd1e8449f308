# libFuzzer targets, one per reader (CTMESH_FUZZ=ON with clang; see fuzz/README.md).
# Every library is built with -fsanitize=address,undefined, the readers' (core, io, meshio) also
# with -fsanitize=fuzzer-no-link (cmake/ctmesh_target.cmake); the targets link libFuzzer's main
# with -fsanitize=fuzzer.
set(CTMESH_FUZZ_TARGETS nrrd nhdr metaimage nifti dicom image_stack stl ply obj off)

# Seed corpus maker (the project's writers + hand-built layouts of the other formats); built
# in every build, so the seeds can also come from a fast non-sanitizer build.
add_executable(ctmesh_fuzz_seeds make_seeds.cpp)
target_link_libraries(ctmesh_fuzz_seeds PRIVATE ctmesh::io ctmesh::meshio ctmesh::phantom ctmesh::mc
  ctmesh::exporters GDCM::GDCM ZLIB::ZLIB ${OpenCV_LIBS})
ctmesh_set_warnings(ctmesh_fuzz_seeds)
if(NOT CTMESH_FUZZ)
  return()
endif()

foreach(t IN LISTS CTMESH_FUZZ_TARGETS)
  add_executable(fuzz_${t} fuzz_${t}.cpp)
  target_compile_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${t} PRIVATE ctmesh::io ctmesh::meshio)
  ctmesh_set_warnings(fuzz_${t})
endforeach()

list(TRANSFORM CTMESH_FUZZ_TARGETS PREPEND fuzz_ OUTPUT_VARIABLE _ctmesh_fuzz_execs)
add_custom_target(fuzz_all DEPENDS ctmesh_fuzz_seeds ${_ctmesh_fuzz_execs})
