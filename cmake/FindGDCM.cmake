# GDCM 3.0 from Debian 12 (libgdcm-dev). Its GDCMConfig.cmake imports the gdcm
# command-line tools as targets and fails when libgdcm-tools is absent, so this
# module finds the headers and libraries directly and creates GDCM::GDCM.
if(NOT TARGET GDCM::GDCM)
  find_path(GDCM_INCLUDE_DIR gdcmReader.h PATH_SUFFIXES gdcm-3.0)
  find_library(GDCM_MSFF_LIBRARY NAMES gdcmMSFF)
  find_library(GDCM_DSED_LIBRARY NAMES gdcmDSED)
  find_library(GDCM_COMMON_LIBRARY NAMES gdcmCommon)
  include(FindPackageHandleStandardArgs)
  find_package_handle_standard_args(GDCM DEFAULT_MSG GDCM_INCLUDE_DIR GDCM_MSFF_LIBRARY
                                    GDCM_DSED_LIBRARY GDCM_COMMON_LIBRARY)
  if(GDCM_FOUND)
    add_library(GDCM::GDCM INTERFACE IMPORTED)
    set_target_properties(GDCM::GDCM PROPERTIES
      INTERFACE_INCLUDE_DIRECTORIES "${GDCM_INCLUDE_DIR}"
      INTERFACE_LINK_LIBRARIES "${GDCM_MSFF_LIBRARY};${GDCM_DSED_LIBRARY};${GDCM_COMMON_LIBRARY}")
  endif()
endif()
