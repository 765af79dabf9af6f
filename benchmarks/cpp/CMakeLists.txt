add_executable(elmcal-bench-kinematics bench_kinematics.cpp)
add_executable(elmcal-bench-elm bench_elm.cpp)
target_link_libraries(elmcal-bench-elm PRIVATE elmcal::elmcal)
target_include_directories(elmcal-bench-elm PRIVATE ${PROJECT_SOURCE_DIR}/cpp/src)  # elm_kernels.hpp
target_link_libraries(elmcal-bench-kinematics PRIVATE elmcal::elmcal)
add_executable(elmcal-bench-compensator bench_compensator.cpp)
target_link_libraries(elmcal-bench-compensator PRIVATE elmcal::elmcal)
add_executable(elmcal-bench-calibration bench_calibration.cpp)
target_link_libraries(elmcal-bench-calibration PRIVATE elmcal::elmcal)
