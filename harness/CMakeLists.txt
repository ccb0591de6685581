target_sources(octbench_core PRIVATE
  src/param.cpp
  src/registries.cpp
  src/plugin_loader.cpp
  src/provenance.cpp
  src/commands.cpp
  src/dataset.cpp
  src/progress.cpp
  src/cmd_dataset.cpp
  src/png.cpp
  src/npz.cpp
  src/cmd_import.cpp
  src/trainer.cpp
  src/evaluation.cpp
  src/plot.cpp
  src/cmd_train.cpp
  src/atomic_file.cpp
)
