// A run folder has one owner: the suite (name, scale and the hash of its
// resolved cells) recorded in owner.json when the folder is first used, and
// one process at a time, held by an exclusive flock on `.lock` for as long as
// the RunFolder lives.
//
// Contract: opening a folder that another process holds, or that belongs to
// another suite or scale, throws InputError naming both and the fix; nothing
// in the folder is touched then.
#pragma once
#include <nlohmann/json.hpp>
#include <string>

namespace octb {

class RunFolder {
 public:
  /// identity: {"suite": name, "scale": scale, "suite_hash": hex}
  RunFolder(const std::string& dir, const nlohmann::json& identity);
  ~RunFolder();
  RunFolder(const RunFolder&) = delete;
  RunFolder& operator=(const RunFolder&) = delete;
  const std::string& dir() const { return dir_; }

 private:
  std::string dir_;
  int fd_ = -1;
};

}  // namespace octb
