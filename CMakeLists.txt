cmake_minimum_required(VERSION 3.18)
project(ctmesh VERSION 0.1.0 LANGUAGES C CXX)

# Options default to ON only when ctmesh is the top-level project.
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(CTMESH_TOPLEVEL ON)
else()
  set(CTMESH_TOPLEVEL OFF)
endif()
option(CTMESH_BUILD_TESTS "Build the GoogleTest suite" ${CTMESH_TOPLEVEL})
option(CTMESH_BUILD_APPS "Build the ctmesh command-line tool" ${CTMESH_TOPLEVEL})
option(CTMESH_WERROR "Treat compiler warnings as errors" OFF)
option(CTMESH_SANITIZE "Build with -fsanitize=address,undefined" OFF)
option(CTMESH_FUZZ "Build the libFuzzer targets of fuzz/ (clang; implies the sanitizers)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)

# Third-party dependencies: Debian 12 packages only (see README).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMesh REQUIRED)
find_package(nanoflann REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(TinyGLTF REQUIRED)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(TBB REQUIRED)
find_package(Threads REQUIRED)
find_package(TetGen REQUIRED)   # cmake/FindTetGen.cmake
find_package(GDCM REQUIRED)     # cmake/FindGDCM.cmake (Debian's GDCMConfig is unusable without gdcm tools)
find_package(LibZip REQUIRED)   # cmake/FindLibZip.cmake

include(cmake/ctmesh_target.cmake)

add_subdirectory(src)
add_subdirectory(exporters)
if(CTMESH_BUILD_APPS)
  add_subdirectory(apps)
endif()
if(CTMESH_FUZZ OR CTMESH_BUILD_TESTS)
  add_subdirectory(fuzz)  # the seed maker always; the fuzz targets with CTMESH_FUZZ
endif()
if(CTMESH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
