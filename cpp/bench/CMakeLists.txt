add_executable(elmcal-bench-kinematics bench_kinematics.cpp)
target_link_libraries(elmcal-bench-kinematics PRIVATE elmcal::elmcal)
