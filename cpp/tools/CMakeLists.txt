# Command-line tools.
add_executable(elmcal-controller controller.cpp)
target_link_libraries(elmcal-controller PRIVATE elmcal::elmcal)
target_include_directories(elmcal-controller PRIVATE ${PROJECT_SOURCE_DIR}/cpp/src)  # atomic_file.hpp
install(TARGETS elmcal-controller RUNTIME DESTINATION bin COMPONENT dev)
