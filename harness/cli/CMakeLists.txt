# The command line: main.cpp builds it from the command registry; one file per
# command, named after it. Compiled as an OBJECT library so that it shares the
# plugins' precompiled LibTorch header.
add_library(octb_cli OBJECT
  main.cpp
  list.cpp
  bench.cpp
  calibrate.cpp
  cache.cpp
  check_plugin.cpp
  compare.cpp
  evaluate.cpp
  export.cpp
  findings.cpp
  import.cpp
  label_max.cpp
  merge.cpp
  parity.cpp
  nightly.cpp
  peak.cpp
  process.cpp
  report.cpp
  run.cpp
  saliency.cpp
  show.cpp
  status.cpp
  submit.cpp
  track.cpp
  train.cpp
)
target_link_libraries(octb_cli PRIVATE octbench::core octb_private_headers CLI11::CLI11)
target_compile_options(octb_cli PRIVATE ${OCTB_WARNINGS})
if(OCTB_USE_PCH)
  target_precompile_headers(octb_cli REUSE_FROM octb_plugin_pch)
endif()
octb_skip_pch_without_torch(octb_cli)
target_sources(octbench PRIVATE $<TARGET_OBJECTS:octb_cli>)
