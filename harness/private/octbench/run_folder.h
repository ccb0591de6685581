// A run folder has one owner: the suite (name, scale and the hash of its
// resolved cells) recorded in owner.json when the folder is first used, and
// one process at a time, held by an exclusive flock on `.lock` for as long as
// the RunFolder lives.
//
// Contract: opening a folder that another process holds, or that belongs to
// another suite or scale, throws InputError naming both and the fix; nothing
// in the folder is touched then. Shared holders (the tasks of a SLURM array,
// each running its own cells) may hold a folder together, never with an
// exclusive one; each of them locks the cells it runs with a CellLock.
#pragma once
#include <nlohmann/json.hpp>
#include <string>

namespace octb {

class RunFolder {
 public:
  /// identity: {"suite": name, "scale": scale, "suite_hash": hex}
  RunFolder(const std::string& dir, const nlohmann::json& identity, bool shared = false);
  ~RunFolder();
  RunFolder(const RunFolder&) = delete;
  RunFolder& operator=(const RunFolder&) = delete;
  const std::string& dir() const { return dir_; }

 private:
  std::string dir_;
  int fd_ = -1;
};

/// One process runs a cell at a time: an exclusive flock on CELL_DIR/.lock,
/// held while the CellLock lives. try_lock() is false when another process
/// holds it; held_elsewhere() asks without taking it.
class CellLock {
 public:
  explicit CellLock(const std::string& cell_dir);
  ~CellLock();
  CellLock(const CellLock&) = delete;
  CellLock& operator=(const CellLock&) = delete;
  bool try_lock();
  static bool held_elsewhere(const std::string& cell_dir);

 private:
  std::string dir_;
  int fd_ = -1;
};

}  // namespace octb
