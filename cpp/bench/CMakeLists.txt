add_executable(elmcal-bench-kinematics bench_kinematics.cpp)
add_executable(elmcal-bench-elm bench_elm.cpp)
target_link_libraries(elmcal-bench-elm PRIVATE elmcal::elmcal)
target_link_libraries(elmcal-bench-kinematics PRIVATE elmcal::elmcal)
