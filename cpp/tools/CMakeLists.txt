# Command-line tools. elmcal-controller: target reader, loop, reporter and a thin main.
add_executable(elmcal-controller controller/main.cpp controller/targets.cpp controller/loop.cpp controller/report.cpp)
target_link_libraries(elmcal-controller PRIVATE elmcal::elmcal nlohmann_json::nlohmann_json)
target_compile_options(elmcal-controller PRIVATE -Wall -Wextra)
install(TARGETS elmcal-controller RUNTIME DESTINATION bin COMPONENT dev)
