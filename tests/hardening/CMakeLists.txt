# Hardening: fuzz regression inputs, resource limits, interruption (issue #8).
ctmesh_add_test(hardening SOURCES fuzz_regressions_test.cpp resource_limits_test.cpp reader_fixes_test.cpp
  LIBS ctmesh::io ctmesh::meshio ${OpenCV_LIBS})
target_compile_definitions(ctmesh_hardening_tests PRIVATE
  CTMESH_FUZZ_REGRESSIONS_DIR="${PROJECT_SOURCE_DIR}/tests/fuzz_regressions")
# interrupt_test.cpp drives the ctmesh executable of this build (skips when it is absent).
target_sources(ctmesh_hardening_tests PRIVATE interrupt_test.cpp)
