# libzip-dev 1.7 on Debian 12: creates LibZip::LibZip from zip.h / libzip.so.
if(NOT TARGET LibZip::LibZip)
  find_path(LibZip_INCLUDE_DIR zip.h)
  find_library(LibZip_LIBRARY NAMES zip)
  include(FindPackageHandleStandardArgs)
  find_package_handle_standard_args(LibZip DEFAULT_MSG LibZip_LIBRARY LibZip_INCLUDE_DIR)
  if(LibZip_FOUND)
    add_library(LibZip::LibZip UNKNOWN IMPORTED)
    set_target_properties(LibZip::LibZip PROPERTIES
      IMPORTED_LOCATION "${LibZip_LIBRARY}"
      INTERFACE_INCLUDE_DIRECTORIES "${LibZip_INCLUDE_DIR}")
  endif()
endif()
