# Fuzz targets for the C++ parsers: model/calibration JSON, URDF, the controller's targets.
# In the ordinary build each target links fuzz_driver.cpp (a bounded, deterministic mutator) and
# ctest runs it over the kept corpus + ELMCAL_FUZZ_RUNS mutants. With ELMCAL_LIBFUZZER=ON (clang,
# `make fuzz`) they link libFuzzer instead, for coverage-guided runs under ASan + UBSan.
option(ELMCAL_LIBFUZZER "Link the fuzz targets with libFuzzer (clang)" OFF)
set(ELMCAL_FUZZ_RUNS 3000 CACHE STRING "mutants per fuzz target in ctest")
set(_corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus)

foreach(name calibration_json calibration_meaning urdf targets)
  if(ELMCAL_LIBFUZZER)
    add_executable(fuzz_${name} fuzz_${name}.cpp)
    target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(fuzz_${name} fuzz_${name}.cpp fuzz_driver.cpp)
    add_test(NAME fuzz_${name} COMMAND fuzz_${name} ${_corpus}/${name} ${ELMCAL_FUZZ_RUNS} 1)
    set_tests_properties(fuzz_${name} PROPERTIES PASS_REGULAR_EXPRESSION "no crash")
  endif()
  target_link_libraries(fuzz_${name} PRIVATE elmcal::elmcal elmcal::kdl)
endforeach()

target_sources(fuzz_targets PRIVATE ${PROJECT_SOURCE_DIR}/cpp/tools/controller/targets.cpp)
target_include_directories(fuzz_targets PRIVATE ${PROJECT_SOURCE_DIR}/cpp/tools/controller)
