find_package(GTest REQUIRED)
add_executable(elmcal_tests
  test_robot_model.cpp
  test_comau.cpp
  test_ik.cpp
  test_elm.cpp
  test_elm_kernels.cpp
  test_compensator.cpp
  test_identification.cpp
  test_planning.cpp
  test_calibration.cpp
  test_bad_input.cpp)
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

# A tiny downstream project: install elmcal into a scratch prefix, then
# find_package(elmcal) and link elmcal::elmcal from a separate CMake project.
set(_prefix ${CMAKE_CURRENT_BINARY_DIR}/consumer-prefix)
add_test(NAME consumer_install
  COMMAND ${CMAKE_COMMAND} --install ${PROJECT_BINARY_DIR} --prefix ${_prefix} --component dev)
add_test(NAME consumer_configure
  COMMAND ${CMAKE_COMMAND} -S ${CMAKE_CURRENT_SOURCE_DIR}/../consumer
          -B ${CMAKE_CURRENT_BINARY_DIR}/consumer-build -DCMAKE_PREFIX_PATH=${_prefix})
add_test(NAME consumer_build
  COMMAND ${CMAKE_COMMAND} --build ${CMAKE_CURRENT_BINARY_DIR}/consumer-build)
add_test(NAME consumer_run COMMAND ${CMAKE_CURRENT_BINARY_DIR}/consumer-build/elmcal_consumer)
set_tests_properties(consumer_install PROPERTIES FIXTURES_SETUP consumer_installed)
set_tests_properties(consumer_configure PROPERTIES FIXTURES_REQUIRED consumer_installed FIXTURES_SETUP consumer_configured)
set_tests_properties(consumer_build PROPERTIES FIXTURES_REQUIRED consumer_configured FIXTURES_SETUP consumer_built)
set_tests_properties(consumer_run PROPERTIES FIXTURES_REQUIRED consumer_built PASS_REGULAR_EXPRESSION "POS\\(1354\\.00, -18\\.00, 764\\.00")

if(ELMCAL_BUILD_EXAMPLES)
  add_test(NAME example_compensator_ik COMMAND example_compensator)
  set_tests_properties(example_compensator_ik PROPERTIES PASS_REGULAR_EXPRESSION "JNT\\(-29\\.15[0-9], 19\\.12[0-9]")
endif()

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
