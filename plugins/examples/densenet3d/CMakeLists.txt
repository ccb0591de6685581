# An out-of-tree octbench plugin. Build it against an octbench build tree or install:
#   cmake -S plugins/examples/densenet3d -B build-plugin -Doctbench_DIR=$PWD/build
#   cmake --build build-plugin
#   build/octbench --plugin build-plugin/octbench_densenet3d.so list architectures
cmake_minimum_required(VERSION 3.18)
project(octbench_densenet3d LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(octbench REQUIRED)

add_library(octbench_densenet3d MODULE densenet3d.cpp)
set_target_properties(octbench_densenet3d PROPERTIES PREFIX "" CXX_VISIBILITY_PRESET hidden)
target_link_libraries(octbench_densenet3d PRIVATE octbench::core)
