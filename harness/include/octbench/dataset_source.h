// Dataset-source plugins: produce an HDF5 dataset file (docs/dataset-format.md)
// from parameters: simulate one, import one, or name an existing file.
#pragma once
#include <functional>
#include <string>

#include "octbench/registry.h"

namespace octb {

/// Contract: materialize(params, cache_dir) returns the path of a complete
/// dataset file. A source that writes writes atomically (temporary file,
/// then rename) and reuses a cached file made from identical parameters.
struct DatasetSourceEntry : EntryBase {
  std::function<std::string(const Params&, const std::string& cache_dir)> materialize;
};

Registry<DatasetSourceEntry>& dataset_sources();

}  // namespace octb

#define OCTB_REGISTER_DATASET_SOURCE(key, help_text, params_list, fn)                     \
  static const bool OCTB_UNIQUE(octb_source_registered_) = ::octb::dataset_sources().add_static([] { \
    ::octb::DatasetSourceEntry e;                                                         \
    e.name = key;                                                                         \
    e.help = help_text;                                                                   \
    e.params = params_list;                                                               \
    e.materialize = fn;                                                                   \
    e.origin = OCTB_BUILTIN_ORIGIN;                                                       \
    return e;                                                                             \
  }())
