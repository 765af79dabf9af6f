# Command-line tools.
add_executable(elmcal-controller controller.cpp)
target_link_libraries(elmcal-controller PRIVATE elmcal::elmcal)
install(TARGETS elmcal-controller RUNTIME DESTINATION bin COMPONENT dev)
