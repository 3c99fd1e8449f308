# Debian's libtet1.5-dev ships tetgen.h and libtet.{a,so} without a CMake config.
# Creates the IMPORTED target TetGen::TetGen (TETLIBRARY defined for its users).
if(NOT TARGET TetGen::TetGen)
  find_path(TetGen_INCLUDE_DIR tetgen.h)
  find_library(TetGen_LIBRARY NAMES tet)
  include(FindPackageHandleStandardArgs)
  find_package_handle_standard_args(TetGen DEFAULT_MSG TetGen_LIBRARY TetGen_INCLUDE_DIR)
  if(TetGen_FOUND)
    add_library(TetGen::TetGen UNKNOWN IMPORTED)
    set_target_properties(TetGen::TetGen PROPERTIES
      IMPORTED_LOCATION "${TetGen_LIBRARY}"
      INTERFACE_INCLUDE_DIRECTORIES "${TetGen_INCLUDE_DIR}"
      INTERFACE_COMPILE_DEFINITIONS "TETLIBRARY")
  endif()
endif()
