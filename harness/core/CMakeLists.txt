# The core library (octbench_core, liboctbench.so). It includes no plugin
# header: scripts/check-layering.sh fails the build if it does.
target_sources(octbench_core PRIVATE
  atomic_file.cpp
  cli.cpp
  dataset.cpp
  evaluation.cpp
  findings.cpp
  frozen_network.cpp
  html_report.cpp
  import_npz.cpp
  import_source.cpp
  layers.cpp
  load_method.cpp
  marker_geometry.cpp
  memory.cpp
  npz.cpp
  paired_stats.cpp
  param.cpp
  plot.cpp
  plugin_loader.cpp
  png.cpp
  pose.cpp
  progress.cpp
  provenance.cpp
  registries.cpp
  representation_ops.cpp
  run_cell.cpp
  run_folder.cpp
  run_results.cpp
  safe_path.cpp
  source_table.cpp
  subprocess.cpp
  suite.cpp
  tracking.cpp
  trainer.cpp
  utf8.cpp
)
