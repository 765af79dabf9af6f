find_package(GTest REQUIRED)
add_executable(elmcal_tests
  test_robot_model.cpp
  test_comau.cpp
  test_ik.cpp
  test_elm.cpp
  test_elm_kernels.cpp
  test_compensator.cpp
  test_identification.cpp
  test_calibration.cpp
  test_hardening.cpp)
# test_elm_kernels.cpp reaches the internal kernels header.
target_include_directories(elmcal_tests PRIVATE ${PROJECT_SOURCE_DIR}/cpp/src)
target_link_libraries(elmcal_tests PRIVATE elmcal::elmcal GTest::gtest_main elmcal::kdl)
target_compile_definitions(elmcal_tests PRIVATE
  ELMCAL_TEST_DATA="${PROJECT_SOURCE_DIR}/data/thesis"
  ELMCAL_ROBOT_DIR="${ELMCAL_ROBOT_DIR}")
if(ELMCAL_FORBID_MALLOC_CHECKS)
  target_compile_definitions(elmcal_tests PRIVATE EIGEN_RUNTIME_NO_MALLOC)
endif()
include(GoogleTest)
gtest_discover_tests(elmcal_tests DISCOVERY_TIMEOUT 60)

# The KDL boundary with AVX on (issue #11): the NumericIK and Compensator tests compiled with
# -mavx2 -mfma, so that the Eigen objects they hand to elmcal and KDL are made under AVX settings
# (Eigen would align them to 32 bytes unless pinned to KDL's 16, see the top CMakeLists.txt).
# Built and run where the build machine has AVX2 (read from /proc/cpuinfo at configure time).
set(_cpuinfo "")
if(EXISTS /proc/cpuinfo)
  file(READ /proc/cpuinfo _cpuinfo)
endif()
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag("-mavx2 -mfma" ELMCAL_HAVE_AVX2_FLAGS)
if(ELMCAL_HAVE_AVX2_FLAGS AND _cpuinfo MATCHES " avx2 " AND _cpuinfo MATCHES " fma ")
  add_executable(elmcal_tests_avx test_robot_model.cpp test_ik.cpp test_compensator.cpp)
  target_compile_options(elmcal_tests_avx PRIVATE -mavx2 -mfma)
  target_link_libraries(elmcal_tests_avx PRIVATE elmcal::elmcal GTest::gtest_main elmcal::kdl)
  target_compile_definitions(elmcal_tests_avx PRIVATE ELMCAL_TEST_DATA="${PROJECT_SOURCE_DIR}/data/thesis"
                             ELMCAL_ROBOT_DIR="${ELMCAL_ROBOT_DIR}")
  if(ELMCAL_FORBID_MALLOC_CHECKS)
    target_compile_definitions(elmcal_tests_avx PRIVATE EIGEN_RUNTIME_NO_MALLOC)
  endif()
  add_test(NAME numeric_ik_avx COMMAND elmcal_tests_avx --gtest_filter=NumericIK.*:Compensator.*:Reachability.*)
endif()
