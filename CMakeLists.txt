cmake_minimum_required(VERSION 3.18)
project(octbench VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
option(OCTB_BUILD_TESTS "Build the tests" ON)
option(OCTB_BUILD_BENCH "Build the Google Benchmark binaries" ON)
option(OCTB_USE_PCH "Precompile the LibTorch headers" ON)
option(OCTB_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer (make sanitize)" OFF)
option(OCTB_FUZZ "Build the libFuzzer targets under fuzz/ (clang; implies OCTB_SANITIZE; make fuzz)" OFF)

if(OCTB_SANITIZE OR OCTB_FUZZ)
  # vptr is left out: LibTorch's types cross the shared-library boundary.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined -fno-sanitize=vptr)
endif()
if(OCTB_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "OCTB_FUZZ needs clang (libFuzzer): cmake -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_C_COMPILER=clang-14")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# LibTorch: Debian's libtorch-dev by default, any other (e.g. CUDA) with -DTorch_DIR=
find_package(Torch REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json REQUIRED)
# libzip's CMake package needs the zip tools installed; pkg-config does not.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)

# Git SHA for provenance, refreshed on every build (written only when it changes).
set(OCTB_GENERATED ${CMAKE_BINARY_DIR}/generated)
add_custom_target(octb_git_sha ALL
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR} -DOUT=${OCTB_GENERATED}/octbench/git_sha.h
          -P ${CMAKE_SOURCE_DIR}/cmake/git_sha.cmake
  BYPRODUCTS ${OCTB_GENERATED}/octbench/git_sha.h)
configure_file(cmake/version.h.in ${OCTB_GENERATED}/octbench/version.h @ONLY)

# Three layers, each a target (docs/architecture.md); the direction is checked
# by the build (scripts/check-layering.sh, run below and in CI):
#   core     octbench_core (liboctbench.so): registries, parameters, datasets,
#            poses, training, evaluation, suites, runs, reporting. It knows no
#            plugin. harness/include/octbench is its public, installed API (what
#            plugins include); harness/private/octbench the runner's and the
#            command line's own headers, neither installed nor seen by plugins.
#   plugins  one OBJECT library per folder under plugins/ (octb_add_plugin in
#            plugins/CMakeLists.txt), each linking octbench::core only; together
#            they are liboctbench_builtins.so. An external plugin links core only.
#   cli      the octbench executable (harness/cli): one file per command.
set(OCTB_WARNINGS -Wall -Wextra -Wno-unused-parameter)
option(OCTB_WERROR "Treat warnings in octbench's own code as errors (CI)" OFF)
if(OCTB_WERROR)
  list(APPEND OCTB_WARNINGS -Werror)
endif()

add_library(octbench_core SHARED)
add_library(octbench::core ALIAS octbench_core)
add_dependencies(octbench_core octb_git_sha)
set_target_properties(octbench_core PROPERTIES OUTPUT_NAME octbench EXPORT_NAME core)
target_include_directories(octbench_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/harness/include>
  $<BUILD_INTERFACE:${OCTB_GENERATED}>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(octbench_core
  PUBLIC ${TORCH_LIBRARIES} Eigen3::Eigen OpenMP::OpenMP_CXX fmt::fmt nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE ${HDF5_C_LIBRARIES} tomlplusplus::tomlplusplus PkgConfig::LIBZIP PNG::PNG ZLIB::ZLIB ${CMAKE_DL_LIBS})
target_include_directories(octbench_core PRIVATE ${HDF5_C_INCLUDE_DIRS}
  ${CMAKE_SOURCE_DIR}/harness/private)
# The core calls nothing it does not link: not a plugin, not the command line.
# (Not under the sanitizers: clang leaves their runtime to the executable.)
if(NOT OCTB_SANITIZE AND NOT OCTB_FUZZ)
  target_link_options(octbench_core PRIVATE LINKER:--no-undefined)
endif()
# The core's private headers, for the command line, the tests, benchmarks and
# fuzzers (a plugin has only octbench::core's public ones).
add_library(octb_private_headers INTERFACE)
target_include_directories(octb_private_headers INTERFACE ${CMAKE_SOURCE_DIR}/harness/private)
target_compile_options(octbench_core PRIVATE ${OCTB_WARNINGS})
if(OCTB_USE_PCH)
  target_precompile_headers(octbench_core PRIVATE <torch/torch.h>)
endif()
add_subdirectory(harness/core)
include(cmake/octb_pch.cmake)
octb_skip_pch_without_torch(octbench_core)

# The built-in plugins.
add_library(octbench_builtins SHARED)
set_target_properties(octbench_builtins PROPERTIES OUTPUT_NAME octbench_builtins)
target_link_libraries(octbench_builtins PRIVATE octbench::core)
add_subdirectory(plugins)

# The layering check: core and cli include no plugin header, a plugin includes
# only the core's headers and its own. Part of every build.
add_custom_target(check_layering ALL
  COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/check-layering.sh ${CMAKE_SOURCE_DIR}
  COMMENT "Checking the core / plugins / cli layering"
  VERBATIM)
add_dependencies(octbench_core check_layering)

# The command line. --no-as-needed: nothing in main() names a built-in, yet
# their registrars must run.
add_executable(octbench)
add_subdirectory(harness/cli)
target_link_libraries(octbench PRIVATE octbench::core octbench_builtins octb_private_headers CLI11::CLI11)
target_link_options(octbench PRIVATE LINKER:--no-as-needed)
target_compile_options(octbench PRIVATE ${OCTB_WARNINGS})
set_target_properties(octbench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
# `octbench bench` finds the PyTorch reference next to its executable.
configure_file(bench/reference_inception3d.py ${CMAKE_BINARY_DIR}/reference_inception3d.py COPYONLY)
install(FILES bench/reference_inception3d.py DESTINATION bin)

# Export for out-of-tree plugins: find_package(octbench) against this build
# tree (octbench_DIR=build) or an install prefix.
install(TARGETS octbench_core EXPORT octbenchTargets LIBRARY DESTINATION lib)
install(TARGETS octbench_builtins LIBRARY DESTINATION lib)
install(TARGETS octbench RUNTIME DESTINATION bin)
# Only the core's headers: a plugin's own headers stay beside its sources.
install(DIRECTORY harness/include/octbench DESTINATION include)
install(DIRECTORY ${OCTB_GENERATED}/octbench DESTINATION include)
install(EXPORT octbenchTargets NAMESPACE octbench:: DESTINATION lib/cmake/octbench)
export(EXPORT octbenchTargets NAMESPACE octbench:: FILE ${CMAKE_BINARY_DIR}/octbenchTargets.cmake)
configure_file(cmake/octbenchConfig.cmake.in ${CMAKE_BINARY_DIR}/octbenchConfig.cmake @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/octbenchConfig.cmake DESTINATION lib/cmake/octbench)

if(OCTB_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(OCTB_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(OCTB_FUZZ)
  add_subdirectory(fuzz)
endif()
