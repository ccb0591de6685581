# The built-in plugins: one OBJECT library per folder, each linking only the
# core (octbench::core), collected into liboctbench_builtins.so. A plugin's own
# headers stay in its folder and are not installed.
#
#   octb_add_plugin(NAME source.cpp ...)

# One precompiled LibTorch header for every plugin (and the cli), compiled once.
add_library(octb_plugin_pch OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/pch.cpp)
target_link_libraries(octb_plugin_pch PRIVATE octbench::core)
target_compile_options(octb_plugin_pch PRIVATE ${OCTB_WARNINGS})
if(OCTB_USE_PCH)
  target_precompile_headers(octb_plugin_pch PRIVATE <torch/torch.h>)
endif()

function(octb_add_plugin name)
  add_library(octb_plugin_${name} OBJECT ${ARGN})
  target_link_libraries(octb_plugin_${name} PRIVATE octbench::core)
  target_compile_options(octb_plugin_${name} PRIVATE ${OCTB_WARNINGS})
  if(OCTB_USE_PCH)
    target_precompile_headers(octb_plugin_${name} REUSE_FROM octb_plugin_pch)
  endif()
  octb_skip_pch_without_torch(octb_plugin_${name})
  target_sources(octbench_builtins PRIVATE $<TARGET_OBJECTS:octb_plugin_${name}>)
endfunction()

octb_add_plugin(architectures architectures/resnet.cpp architectures/inception.cpp
  architectures/torchscript.cpp)
octb_add_plugin(representations representations/projections.cpp)
octb_add_plugin(metrics metrics/pose_metrics.cpp)
octb_add_plugin(method_cnn methods/cnn/cnn.cpp)
octb_add_plugin(method_zhang_woern methods/zhang_woern/zhang_woern.cpp methods/zhang_woern/feature_registration.cpp
                methods/zhang_woern/marker_model.cpp)
octb_add_plugin(dataset_simulator datasets/simulator/simulator.cpp datasets/simulator/simulate_source.cpp
                datasets/simulator/simulate_command.cpp)
target_link_libraries(octb_plugin_dataset_simulator PRIVATE CLI11::CLI11)
octb_add_plugin(reporters reporters/tables.cpp)

# What tests and benchmarks of the built-ins may include beside the core's
# headers: the plugins' own (e.g. plugins/datasets/simulator/simulator.h).
add_library(octb_plugin_headers INTERFACE)
target_include_directories(octb_plugin_headers INTERFACE ${CMAKE_SOURCE_DIR})
