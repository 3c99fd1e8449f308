include(GoogleTest)
find_package(GTest REQUIRED)

# ctmesh_add_test(NAME SOURCES ... LIBS ...) builds the runner ctmesh_NAME_tests for one
# module (tests/<module>/) and registers every TEST with ctest via gtest_discover_tests.
# (One runner per module instead of one for all: modules build and relink independently.)
function(ctmesh_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(ctmesh_${name}_tests ${T_SOURCES})
  target_link_libraries(ctmesh_${name}_tests PRIVATE ctmesh::test_support ${T_LIBS} GTest::gtest GTest::gtest_main)
  ctmesh_set_warnings(ctmesh_${name}_tests)
  gtest_discover_tests(ctmesh_${name}_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endfunction()

add_subdirectory(support)
add_subdirectory(core)
add_subdirectory(segment)
add_subdirectory(check)
add_subdirectory(pointcloud)
add_subdirectory(io)
add_subdirectory(surface)
add_subdirectory(meshio)
add_subdirectory(exporters)
add_subdirectory(tetmesh)
