// Dataset-source plugins: what a suite's [datasets.NAME.SOURCE] table turns
// into an HDF5 dataset file (docs/dataset-format.md). The simulator plugin
// registers "simulate", the core registers "import" (.npz volumes) and
// "file" (an existing dataset, `file = "x.h5"` for short); a suite may name
// any registered source.
#pragma once
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "octbench/registry.h"

namespace octb {

/// What a suite knows that a source may use while resolving its table.
struct DatasetSourceContext {
  std::string dataset;                 // the dataset's name in the suite
  std::string suite_dir;               // relative paths are resolved against it
  std::string scale;                   // the scale's name (for messages)
  std::optional<int64_t> scale_count;  // the scale's volume count, when it sets one
  std::optional<int64_t> scale_size;   // the scale's stored edge length, when it sets one
  std::optional<std::string> dir;      // --dataset-dir NAME=DIR for this dataset
};

/// Contract:
///  - `params` lists the keys the table may hold (the suite refuses any other,
///    naming them), with help text and defaults for `octbench list datasets`.
///  - resolve(table, ctx, volume_size, issues) validates the table (TOML
///    values as JSON), appends every problem to `issues` (key: the table key
///    it concerns, "" for the table itself) and returns the resolved
///    settings, complete with defaults. The settings, with
///    cache_key_extra(settings) when set, are the dataset's cache key: equal
///    settings must mean an equal dataset. `volume_size` gets the stored edge
///    length.
///  - write(dataset, settings, path) writes the dataset file at `path`
///    atomically (temporary file, then rename); it may print one line.
///  - A source that names a file that exists already sets existing(settings)
///    (its path) instead: nothing is written or cached.
struct DatasetSourceEntry : EntryBase {
  std::string what;  // "a simulated dataset", for messages
  std::function<nlohmann::json(const nlohmann::json& table, const DatasetSourceContext& ctx,
                               int64_t& volume_size, std::vector<ParamIssue>& issues)>
      resolve;
  std::function<std::string(const nlohmann::json& settings)> cache_key_extra;
  std::function<void(const std::string& dataset, const nlohmann::json& settings,
                     const std::string& path)>
      write;
  std::function<std::string(const nlohmann::json& settings)> existing;
};

Registry<DatasetSourceEntry>& dataset_sources();

}  // namespace octb

/// Registers a DatasetSourceEntry built by `make_entry` (a function returning one).
#define OCTB_REGISTER_DATASET_SOURCE(make_entry)           \
  static const bool OCTB_UNIQUE(octb_source_registered_) = \
      ::octb::dataset_sources().add_static([] {            \
        ::octb::DatasetSourceEntry e = make_entry();       \
        e.origin = OCTB_BUILTIN_ORIGIN;                    \
        return e;                                          \
      }())
