# Orocos KDL as an imported target, elmcal::kdl. Debian's orocos_kdl config sets only a library
# name (orocos_kdl_LIBRARIES = orocos-kdl), no target; an absolute path in elmcal's exported
# link interface would break relocated installs. Used by the build and by elmcalConfig.cmake.
if(NOT TARGET elmcal::kdl)
  find_package(orocos_kdl REQUIRED)
  find_library(ELMCAL_KDL_LIBRARY NAMES orocos-kdl HINTS ${orocos_kdl_LIBRARY_DIRS} REQUIRED)
  add_library(elmcal::kdl UNKNOWN IMPORTED)
  set_target_properties(elmcal::kdl PROPERTIES IMPORTED_LOCATION "${ELMCAL_KDL_LIBRARY}")
  if(orocos_kdl_INCLUDE_DIRS)
    set_target_properties(elmcal::kdl PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${orocos_kdl_INCLUDE_DIRS}")
  endif()
endif()
