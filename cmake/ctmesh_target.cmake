# ctmesh_add_library(NAME SOURCES...) creates the static library ctmesh_NAME with
# the alias ctmesh::NAME, C++17, per-target warnings and the project's include root.
function(ctmesh_add_library name)
  add_library(ctmesh_${name} STATIC ${ARGN})
  add_library(ctmesh::${name} ALIAS ctmesh_${name})
  target_compile_features(ctmesh_${name} PUBLIC cxx_std_17)
  target_include_directories(ctmesh_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
  ctmesh_set_warnings(ctmesh_${name})
  if(CTMESH_FUZZ AND name IN_LIST CTMESH_FUZZED_LIBS)
    target_compile_options(ctmesh_${name} PRIVATE -fsanitize=fuzzer-no-link)
  endif()
endfunction()

function(ctmesh_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wno-unused-parameter)
  if(CTMESH_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# Sanitizers (CTMESH_SANITIZE) and libFuzzer instrumentation (CTMESH_FUZZ, clang only; it
# implies the sanitizers, since a fuzzer without them misses most memory errors). Every
# report aborts (-fno-sanitize-recover=all), so ctest and libFuzzer see it as a failure.
# tests/sanitizer.supp lists the known reports of uninstrumented Debian libraries.
if(CTMESH_FUZZ AND NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "CTMESH_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang")
endif()
if(CTMESH_SANITIZE OR CTMESH_FUZZ)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_compile_definitions(CTMESH_SANITIZED=1)
  add_link_options(-fsanitize=address,undefined)
endif()
# Coverage instrumentation only where the fuzz targets (fuzz/) spend their time: the readers
# and what they call. It slows the code it is in, and the same build runs the whole test suite
# under the sanitizers (tests/run_tests.sh), whose heavy parts are the geometry libraries.
set(CTMESH_FUZZED_LIBS core io meshio)
