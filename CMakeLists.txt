cmake_minimum_required(VERSION 3.18)
# One version source: the VERSION file (pyproject.toml reads it too).
file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/VERSION ELMCAL_VERSION LIMIT_COUNT 1)
project(elmcal VERSION ${ELMCAL_VERSION} LANGUAGES CXX)

option(ELMCAL_BUILD_TESTS "Build the C++ tests (GoogleTest, ctest)" OFF)
option(ELMCAL_BUILD_PYTHON "Build the Python module elmcal._core" OFF)
option(ELMCAL_BUILD_TOOLS "Build the command-line tools (elmcal-controller)" ON)
option(ELMCAL_BUILD_BENCHMARKS "Build the C++ benchmarks" OFF)
option(ELMCAL_BUILD_EXAMPLES "Build the C++ examples (run by ctest with the tests)" OFF)
option(ELMCAL_BUILD_FUZZERS "Build the parser fuzz targets (bounded runs in ctest; libFuzzer with make fuzz)" ${ELMCAL_BUILD_TESTS})
option(ELMCAL_FORBID_MALLOC_CHECKS "Compile the tests' no-heap-allocation checks" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Dependencies: Debian packages libeigen3-dev, liborocos-kdl-dev, liburdfdom-dev.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
include(cmake/elmcalKDL.cmake)  # elmcal::kdl
find_package(urdfdom REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

# Shared data (data/): robot URDFs, twin presets, the thesis's Appendix A. The C++ core compiles the
# robots in as presets; the Python package installs all of it as package data (below).
set(ELMCAL_ROBOT_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data/robots)
file(GLOB ELMCAL_URDFS CONFIGURE_DEPENDS ${ELMCAL_ROBOT_DIR}/*.urdf)
set(ELMCAL_PRESET_ENTRIES "")
foreach(urdf ${ELMCAL_URDFS})
  get_filename_component(preset ${urdf} NAME_WE)
  file(READ ${urdf} text)
  string(APPEND ELMCAL_PRESET_ENTRIES "    {\"${preset}\", R\"elmcal_urdf(${text})elmcal_urdf\"},\n")
endforeach()
configure_file(cpp/src/presets.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/presets.cpp @ONLY)

add_library(elmcal
  cpp/src/robot_model.cpp
  cpp/src/urdf_loader.cpp
  cpp/src/comau.cpp
  cpp/src/ik.cpp
  cpp/src/ik_numeric.cpp
  cpp/src/elm.cpp
  cpp/src/elm_selection.cpp
  cpp/src/elm_kernels.cpp
  cpp/src/model_file.cpp
  cpp/src/compensator.cpp
  cpp/src/identification.cpp
  cpp/src/parameter_jacobian.cpp
  cpp/src/planning.cpp
  cpp/src/joint_error_model.cpp
  cpp/src/joint_errors.cpp
  cpp/src/joint_error_solve.cpp
  cpp/src/joint_error_domain.cpp
  cpp/src/joint_error_design.cpp
  cpp/src/folds.cpp
  cpp/src/calibration.cpp
  cpp/src/calibration_file_write.cpp
  cpp/src/calibration_file_read.cpp
  cpp/src/calibration_file_check.cpp
  cpp/src/domain.cpp
  cpp/src/calibrate.cpp
  cpp/src/registration.cpp
  cpp/src/calibrate_report.cpp
  cpp/src/calibration_stages.cpp
  cpp/src/atomic_file.cpp
  cpp/src/version.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/generated/presets.cpp)
add_library(elmcal::elmcal ALIAS elmcal)
target_include_directories(elmcal PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/cpp/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(elmcal
  PUBLIC Eigen3::Eigen elmcal::kdl
  PRIVATE urdfdom::urdfdom_model nlohmann_json::nlohmann_json)
target_compile_options(elmcal PRIVATE -Wall -Wextra -Wpedantic)
target_compile_definitions(elmcal PRIVATE ELMCAL_VERSION="${PROJECT_VERSION}")
# The KDL boundary: Debian's KDL is built with SSE2 and no sanitizer, so its Eigen objects are
# 16-byte aligned and freed with free(). Eigen objects cross that boundary (allocated in elmcal's
# inline code, resized or freed inside KDL), so every side must use the same allocator. Eigen
# switches to its own offset-pointer allocator under AddressSanitizer (Memory.h drops
# EIGEN_GLIBC_MALLOC_ALREADY_ALIGNED with __SANITIZE_ADDRESS__) and with -mavx (32-byte
# alignment): pinning both settings to what KDL uses keeps malloc/free on both sides. In a plain
# build these are Eigen's own defaults; PUBLIC, so that code linking elmcal agrees too.
target_compile_definitions(elmcal PUBLIC EIGEN_MAX_ALIGN_BYTES=16 EIGEN_MALLOC_ALREADY_ALIGNED=1)
# The kernels pass vector types only between always-inline functions: no ABI to keep.
set_source_files_properties(cpp/src/elm_kernels.cpp PROPERTIES COMPILE_OPTIONS "-Wno-psabi;-ffp-contract=fast")
set_target_properties(elmcal PROPERTIES EXPORT_NAME elmcal)

if(ELMCAL_BUILD_TOOLS)
  add_subdirectory(cpp/tools)
endif()
if(ELMCAL_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks/cpp)
endif()
if(ELMCAL_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(ELMCAL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
if(ELMCAL_BUILD_FUZZERS)
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()
if(ELMCAL_BUILD_PYTHON)
  find_package(Python 3.8 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE cpp/python/bindings.cpp cpp/python/bind_kinematics.cpp cpp/python/bind_elm.cpp
  cpp/python/bind_calibration.cpp cpp/python/bind_identification.cpp cpp/python/bind_joint_errors.cpp
  cpp/python/bind_compensation.cpp)
  target_link_libraries(_core PRIVATE elmcal::elmcal)
  install(TARGETS _core LIBRARY DESTINATION elmcal COMPONENT python)
  install(DIRECTORY data/robots data/twins data/thesis DESTINATION elmcal COMPONENT python)
endif()

# Installed CMake package: find_package(elmcal) + target elmcal::elmcal.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS elmcal EXPORT elmcalTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev)
install(DIRECTORY cpp/include/elmcal DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT dev)
install(EXPORT elmcalTargets NAMESPACE elmcal:: FILE elmcalTargets.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/elmcal COMPONENT dev)
configure_package_config_file(cmake/elmcalConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/elmcalConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/elmcal)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/elmcalConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/elmcalConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/elmcalConfigVersion.cmake ${CMAKE_CURRENT_SOURCE_DIR}/cmake/elmcalKDL.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/elmcal COMPONENT dev)
