// The cell cache (docs/cluster.md): finished cells stored by a content hash of
// everything that determines their result, shared across runs and suites, so
// that a configuration is trained once.
//
// Key: the stable hash of {the method's resolved configuration, the dataset's
// content hash, the label maxima, the training settings with the seed and the
// device, the thread count, the octbench version, the LibTorch version, the
// content hash of every file a parameter names (a TorchScript architecture),
// and OpenBLAS's thread count when it is not OpenBLAS's own default
// (blas_threads.h: entries from before octbench set it had the default)}.
// Entry: DIR/<key>/ holds a copy of the cell folder (metrics.json,
// predictions.csv, curves, model/) without checkpoints, and entry.json (the
// key's inputs, the suite and cell it came from, when it was stored).
//
// Contract: store() writes into DIR/.partial-<key>-<pid> and renames it into
// place, so an entry is complete or absent; a concurrent store of the same key
// keeps the first. restore() copies an entry into a cell folder and marks its
// last use. Nothing outside DIR and the cell folder is written.
#pragma once
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace octb {

class Dataset;

/// The cache `run` and `submit` use without --cache: $OCTBENCH_CELL_CACHE
/// when set ("off": none), else results/cache/cells.
std::string default_cell_cache();

/// Hash of a dataset's content: its volumes (through their stored CRC-32s),
/// poses, splits, objects, shape, spacing and marker. Equal for the same data
/// written twice; different when any volume, label or split differs.
std::string dataset_content_hash(const Dataset& d);

/// The key's inputs (documented above) and the key itself (16 hex digits).
struct CellKey {
  nlohmann::json inputs;
  std::string hex;
};
/// `files`: file_param_hashes of the method's parameters (param.h); part of
/// the key only when not empty, so a key without files is as before.
CellKey cell_cache_key(const nlohmann::json& method_config, const std::string& dataset_hash,
                       const std::vector<double>& label_max, const nlohmann::json& training,
                       int threads, const nlohmann::json& files = nlohmann::json::object());

struct CacheEntry {
  std::string key, path, suite, cell;
  std::string stored, last_used;  // UTC ISO times
  uint64_t bytes = 0;
};

class CellCache {
 public:
  explicit CellCache(std::string dir) : dir_(std::move(dir)) {}
  const std::string& dir() const { return dir_; }
  /// The entry's folder if the key is stored.
  std::optional<std::string> find(const std::string& key) const;
  /// Copies a finished cell (metrics.json status ok) into the cache.
  void store(const CellKey& key, const std::string& cell_dir, const std::string& suite,
             const std::string& cell) const;
  /// Copies the entry into cell_dir (created; files there are replaced) and
  /// writes cell_dir/cached.json naming the entry.
  void restore(const std::string& key, const std::string& cell_dir) const;
  std::vector<CacheEntry> list() const;
  /// Removes entries unused for `older_than_days` (< 0: no age limit), then the
  /// least recently used until the cache holds at most `max_bytes` (0: no limit),
  /// and partial entries of dead processes. Returns what was (or, with dry_run,
  /// would be) removed.
  std::vector<CacheEntry> gc(double older_than_days, uint64_t max_bytes, bool dry_run) const;

 private:
  std::string dir_;
};

}  // namespace octb
