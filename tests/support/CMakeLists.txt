add_library(ctmesh_test_support STATIC test_paths.cpp shapes.cpp)
add_library(ctmesh::test_support ALIAS ctmesh_test_support)
target_compile_features(ctmesh_test_support PUBLIC cxx_std_17)
target_include_directories(ctmesh_test_support PUBLIC ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/src)
# Absolute paths, so tests run from any working directory (STYLE §6).
target_compile_definitions(ctmesh_test_support PUBLIC
  CTMESH_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
  CTMESH_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
  CTMESH_BINARY_DIR="${PROJECT_BINARY_DIR}")
target_link_libraries(ctmesh_test_support PUBLIC GTest::gtest ctmesh::core)
