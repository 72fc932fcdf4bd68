# A separate project that uses the installed hapgen package, as a user's would.
cmake_minimum_required(VERSION 3.16)
project(hapgen_downstream LANGUAGES C CXX)
find_package(hapgen 0.1 REQUIRED)
add_executable(demo_c ${EXAMPLES}/torus_demo.c)
target_link_libraries(demo_c PRIVATE hapgen::torus)
add_executable(demo_cpp ${EXAMPLES}/torus_demo.cpp)
target_link_libraries(demo_cpp PRIVATE hapgen::torus)
set_target_properties(demo_cpp PROPERTIES CXX_STANDARD 17)
