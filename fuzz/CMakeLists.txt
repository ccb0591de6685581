# libFuzzer targets beside the readers (docs/security.md), built with
# -DOCTB_FUZZ=ON by clang. Each links the core (instrumented with
# -fsanitize=fuzzer-no-link plus ASan and UBSan) and -fsanitize=fuzzer.
foreach(target npz h5 suite model run_json)
  add_executable(${target}_fuzzer ${target}_fuzzer.cpp)
  target_link_libraries(${target}_fuzzer PRIVATE octbench::core octbench_builtins octb_private_headers)
  target_link_options(${target}_fuzzer PRIVATE LINKER:--no-as-needed)
  target_link_options(${target}_fuzzer PRIVATE -fsanitize=fuzzer)
  set_target_properties(${target}_fuzzer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
endforeach()
