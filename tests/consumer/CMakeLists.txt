# A controller-side project that links the installed elmcal.
cmake_minimum_required(VERSION 3.18)
project(elmcal_consumer LANGUAGES CXX)
find_package(elmcal 0.2 REQUIRED)
add_executable(elmcal_consumer main.cpp)
target_link_libraries(elmcal_consumer PRIVATE elmcal::elmcal)
