find_package(Catch2 REQUIRED)
include(Catch)

# The test files with the tags `make sanitize` runs under ASan + UBSan
# (scripts/fuzz.sh tests): the readers, parameters, registries, metrics and
# tables. A sanitizer build compiles only these into octbench_sanitize_tests.
set(OCTB_SANITIZE_TEST_SOURCES
  test_params.cpp
  test_registry.cpp
  test_metrics.cpp
  test_datasets.cpp
  test_import.cpp
  test_tables.cpp
  test_suites.cpp
  test_hostile_inputs.cpp
  test_user_facing.cpp
)
set(OCTB_OTHER_TEST_SOURCES
  test_plugins.cpp
  test_architectures.cpp
  test_representations.cpp
  test_training.cpp
  test_baseline.cpp
  test_tracking.cpp
  test_saliency.cpp
  test_findings.cpp
  test_conformance.cpp
  test_parallelism.cpp
  test_torchscript.cpp
  test_nightly.cpp
  test_sequential.cpp
  test_suite_run.cpp
  test_uncertainty.cpp
  test_decide.cpp
  test_parity.cpp
)

# A Catch2 test executable: the core, the built-ins and the built-ins' own headers.
function(octb_add_test_executable name)
  add_executable(${name} main.cpp ${ARGN})
  target_link_libraries(${name} PRIVATE octbench::core octbench_builtins octb_plugin_headers octb_private_headers Catch2::Catch2)
  target_link_options(${name} PRIVATE LINKER:--no-as-needed)
  target_compile_definitions(${name} PRIVATE
    OCTB_BINARY="$<TARGET_FILE:octbench>"
    OCTB_TEST_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    OCTB_TEST_BUILD_DIR="${CMAKE_BINARY_DIR}"
    OCTB_BAD_NO_ENTRY_SO="$<TARGET_FILE:octb_bad_no_entry>"
    OCTB_BAD_API_SO="$<TARGET_FILE:octb_bad_api>"
    OCTB_BAD_COLLISION_SO="$<TARGET_FILE:octb_bad_collision>"
    OCTB_EXAMPLE_PLUGIN_SO="${CMAKE_BINARY_DIR}/example-plugin/octbench_plain_cnn.so"
    OCTB_DENSENET3D_SO="${CMAKE_BINARY_DIR}/densenet3d-plugin/octbench_densenet3d.so")
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${HDF5_C_INCLUDE_DIRS})
  target_link_libraries(${name} PRIVATE ${HDF5_C_LIBRARIES} PkgConfig::LIBZIP ZLIB::ZLIB)
  if(OCTB_USE_PCH)
    target_precompile_headers(${name} PRIVATE <torch/torch.h> <catch2/catch.hpp>)
  endif()
  add_dependencies(${name} octbench)
  octb_skip_pch_without_torch(${name})  # main.cpp among them
endfunction()

find_package(ZLIB REQUIRED)
octb_add_test_executable(octbench_tests ${OCTB_SANITIZE_TEST_SOURCES} ${OCTB_OTHER_TEST_SOURCES})
if(OCTB_SANITIZE)
  octb_add_test_executable(octbench_sanitize_tests ${OCTB_SANITIZE_TEST_SOURCES})
endif()

# Broken plugins for the loader's refusal tests.
foreach(kind NO_ENTRY API COLLISION)
  string(TOLOWER ${kind} lower)
  add_library(octb_bad_${lower} MODULE plugins/bad_plugins.cpp)
  target_compile_definitions(octb_bad_${lower} PRIVATE OCTB_BAD_${kind})
  target_include_directories(octb_bad_${lower} PRIVATE ${CMAKE_SOURCE_DIR}/harness/include)
  if(kind STREQUAL "COLLISION")
    target_link_libraries(octb_bad_${lower} PRIVATE octbench_core)
  endif()
  add_dependencies(octbench_tests octb_bad_${lower})
  if(OCTB_SANITIZE)
    add_dependencies(octbench_sanitize_tests octb_bad_${lower})
  endif()
endforeach()

# [heavy]: tests that train with every core (--threads 0 or 2); ctest gives each
# the whole machine (PROCESSORS), so `ctest -j 2` does not put two of them, or
# one and another test, on 2 cores at once.
catch_discover_tests(octbench_tests TEST_SPEC "~[example]~[heavy]" PROPERTIES TIMEOUT 900)
include(ProcessorCount)
ProcessorCount(OCTB_NPROC)
if(OCTB_NPROC LESS 1)
  set(OCTB_NPROC 2)
endif()
catch_discover_tests(octbench_tests TEST_SPEC "[heavy]~[example]" TEST_SUFFIX " (heavy)"
  PROPERTIES TIMEOUT 900 PROCESSORS ${OCTB_NPROC})

# The out-of-tree example plugin, built the way a user builds it: its own
# CMake project against this build tree's exported package.
add_test(NAME example_plugin_build
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR}/plugins/examples/plain_cnn
          -DBIN=${CMAKE_BINARY_DIR}/example-plugin -Doctbench_DIR=${CMAKE_BINARY_DIR}
          -DTorch_DIR=${Torch_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/build_example_plugin.cmake)
set_tests_properties(example_plugin_build PROPERTIES FIXTURES_SETUP example_plugin TIMEOUT 900)
# DenseNet3D, the architecture plugin of the real-data comparison, alike
add_test(NAME densenet3d_plugin_build
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR}/plugins/examples/densenet3d
          -DBIN=${CMAKE_BINARY_DIR}/densenet3d-plugin -Doctbench_DIR=${CMAKE_BINARY_DIR}
          -DTorch_DIR=${Torch_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/build_example_plugin.cmake)
set_tests_properties(densenet3d_plugin_build PROPERTIES FIXTURES_SETUP example_plugin TIMEOUT 900)
# `make example-plugins` (cmake --build BUILD --target example-plugins): both
# example plugins where the tests build them, e.g. the DenseNet3D plugin that
# suites/real/needle.toml loads from build/densenet3d-plugin
add_custom_target(example-plugins
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR}/plugins/examples/plain_cnn
          -DBIN=${CMAKE_BINARY_DIR}/example-plugin -Doctbench_DIR=${CMAKE_BINARY_DIR}
          -DTorch_DIR=${Torch_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/build_example_plugin.cmake
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR}/plugins/examples/densenet3d
          -DBIN=${CMAKE_BINARY_DIR}/densenet3d-plugin -Doctbench_DIR=${CMAKE_BINARY_DIR}
          -DTorch_DIR=${Torch_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/build_example_plugin.cmake
  DEPENDS octbench
  USES_TERMINAL)
add_test(NAME example_plugin_loads COMMAND octbench_tests "[example]")
set_tests_properties(example_plugin_loads PROPERTIES FIXTURES_REQUIRED example_plugin TIMEOUT 900)

# The SLURM route against a real single-node cluster (docs/cluster.md): the
# fixture starts scripts/slurm-local.sh unless a cluster answers already, and
# stops only a cluster it started.
set(OCTB_SLURM_TEST ${CMAKE_CURRENT_SOURCE_DIR}/slurm/slurm_test.sh)
add_test(NAME slurm_up COMMAND bash ${OCTB_SLURM_TEST} up)
add_test(NAME slurm_down COMMAND bash ${OCTB_SLURM_TEST} down)
set_tests_properties(slurm_up PROPERTIES FIXTURES_SETUP slurm LABELS slurm TIMEOUT 600)
set_tests_properties(slurm_down PROPERTIES FIXTURES_CLEANUP slurm LABELS slurm)
foreach(scenario array requeue retry cache ensemble decide)
  add_test(NAME slurm_${scenario}
    COMMAND bash ${OCTB_SLURM_TEST} $<TARGET_FILE:octbench> ${scenario} ${CMAKE_BINARY_DIR}/slurm-tests/${scenario})
  set_tests_properties(slurm_${scenario} PROPERTIES FIXTURES_REQUIRED slurm LABELS slurm
    SKIP_RETURN_CODE 77 RESOURCE_LOCK slurm TIMEOUT 900)
endforeach()

# The layering check (also part of every build).
add_test(NAME layering COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/check-layering.sh ${CMAKE_SOURCE_DIR})

# The benchmark binary runs (a smoke run; the figures come from `make bench`).
if(OCTB_BUILD_BENCH)
  add_test(NAME bench_smoke COMMAND octbench_bench --benchmark_filter=Representation/vol$ --benchmark_min_time=0.01)
endif()
