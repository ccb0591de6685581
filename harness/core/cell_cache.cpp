#include "octbench/cell_cache.h"

#include <fmt/format.h>
#include <torch/version.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "octbench/atomic_file.h"
#include "octbench/blas_threads.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/provenance.h"
#include "octbench/safe_path.h"
#include "octbench/stable_hash.h"
#include "octbench/subprocess.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

template <typename T>
void append_bytes(std::string& out, const T* p, size_t n) {
  out.append(reinterpret_cast<const char*>(p), n * sizeof(T));
}

// What a cached cell holds: everything but checkpoints and per-process files.
bool cacheable(const fs::path& rel) {
  const std::string name = rel.filename().string();
  if (rel.begin()->string() == "checkpoints") return false;
  return !(name.rfind("checkpoint-", 0) == 0 || name == ".lock" || name == "task.json" ||
           name == "failed.json" || name == "cached.json" ||
           name.find(".partial-") != std::string::npos);
}

void copy_tree(const fs::path& from, const fs::path& to, bool filter) {
  fs::create_directories(to);
  for (auto it = fs::recursive_directory_iterator(from); it != fs::recursive_directory_iterator();
       ++it) {
    const fs::path rel = fs::relative(it->path(), from);
    if (it->is_symlink()) continue;  // a cell folder holds none; never follow one
    if (filter && !cacheable(rel)) {
      if (it->is_directory()) it.disable_recursion_pending();
      continue;
    }
    if (it->is_directory())
      fs::create_directories(to / rel);
    else if (it->is_regular_file())
      fs::copy_file(it->path(), to / rel, fs::copy_options::overwrite_existing);
  }
}

uint64_t tree_bytes(const fs::path& p) {
  uint64_t n = 0;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(p, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec))
    if (it->is_regular_file(ec)) n += it->file_size(ec);
  return n;
}

nlohmann::json read_json(const fs::path& p) {
  std::ifstream f(p);
  auto j = nlohmann::json::parse(f, nullptr, false);
  return j.is_discarded() ? nlohmann::json() : j;
}

bool is_key(const std::string& s) {
  return s.size() == 16 && std::all_of(s.begin(), s.end(), [](char c) {
           return std::isxdigit(static_cast<unsigned char>(c));
         });
}

}  // namespace

std::string default_cell_cache() {
  if (const char* e = std::getenv("OCTBENCH_CELL_CACHE"); e && *e) return e;
  return (fs::path("results") / "cache" / "cells").string();
}

std::string dataset_content_hash(const Dataset& d) {
  std::string b;
  const auto& m = d.meta();
  b += fmt::format("n={};shape={},{},{};spacing={:.17g},{:.17g},{:.17g};marker={};", d.size(),
                   m.shape[0], m.shape[1], m.shape[2], m.spacing_mm[0], m.spacing_mm[1],
                   m.spacing_mm[2], m.marker);
  append_bytes(b, d.volume_crc32().data(), d.volume_crc32().size());
  append_bytes(b, d.poses().data(), static_cast<size_t>(d.poses().size()));
  for (const char* s : {"train", "val", "test"}) {
    b += s;
    append_bytes(b, d.split(s).data(), d.split(s).size());
  }
  append_bytes(b, d.objects().data(), static_cast<size_t>(d.objects().size()));
  for (const auto& n : m.object_names) b += n + ";";
  return fmt::format("{:016x}", stable_hash(b));
}

CellKey cell_cache_key(const nlohmann::json& method_config, const std::string& dataset_hash,
                       const std::vector<double>& label_max, const nlohmann::json& training,
                       int threads, const nlohmann::json& files) {
  CellKey k;
  k.inputs = {{"cache_schema", 1},
              {"method", method_config},
              {"dataset_content", dataset_hash},
              {"label_max", label_max},
              {"training", training},
              {"threads", threads},
              {"octbench_version", octbench_version()},
              {"libtorch_version", TORCH_VERSION}};
  if (!files.empty()) k.inputs["files"] = files;
  // OpenBLAS's threads change the numbers of a product it splits. Named only when they
  // differ from OpenBLAS's own default, which every entry from before they were set had,
  // so those entries still match where they are the same configuration.
  if (blas_threads() != blas_default_threads()) k.inputs["blas_threads"] = blas_threads();
  k.hex = fmt::format("{:016x}", stable_hash(k.inputs.dump()));
  return k;
}

std::optional<std::string> CellCache::find(const std::string& key) const {
  const fs::path p = fs::path(dir_) / key;
  std::error_code ec;
  if (fs::is_regular_file(p / "entry.json", ec) && fs::is_regular_file(p / "metrics.json", ec))
    return p.string();
  return std::nullopt;
}

void CellCache::store(const CellKey& key, const std::string& cell_dir, const std::string& suite,
                      const std::string& cell) const {
  if (find(key.hex)) return;
  fs::create_directories(dir_);
  const fs::path tmp = fs::path(dir_) / fmt::format(".partial-{}-{}", key.hex, getpid());
  std::error_code ec;
  fs::remove_all(tmp, ec);
  try {
    copy_tree(cell_dir, tmp, true);
    const std::string now = iso_time_now();
    write_text_atomic((tmp / "entry.json").string(),
                      nlohmann::json{{"key", key.hex},
                                     {"inputs", key.inputs},
                                     {"suite", suite},
                                     {"cell", cell},
                                     {"stored", now},
                                     {"from", fs::absolute(cell_dir).string()}}
                              .dump(2) +
                          "\n");
    fs::rename(tmp, fs::path(dir_) / key.hex, ec);  // fails if another process stored it first
    if (ec) fs::remove_all(tmp, ec);
    fsync_dir(dir_);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
}

void CellCache::restore(const std::string& key, const std::string& cell_dir) const {
  const auto entry = find(key);
  if (!entry) throw Error(fmt::format("cell cache '{}' has no entry {}", dir_, key));
  fs::create_directories(cell_dir);
  for (const auto& e : fs::directory_iterator(*entry)) {
    const std::string name = e.path().filename().string();
    if (name == "entry.json" || e.is_symlink()) continue;
    if (e.is_directory()) {
      std::error_code ec;
      fs::remove_all(fs::path(cell_dir) / name, ec);
      copy_tree(e.path(), fs::path(cell_dir) / name, false);
    } else if (e.is_regular_file() && name != "metrics.json") {
      fs::copy_file(e.path(), fs::path(cell_dir) / name, fs::copy_options::overwrite_existing);
    }
  }
  write_text_atomic(
      (fs::path(cell_dir) / "cached.json").string(),
      nlohmann::json{
          {"key", key}, {"entry", fs::absolute(*entry).string()}, {"restored", iso_time_now()}}
              .dump(2) +
          "\n");
  // metrics.json last: a cell folder with it is a finished cell.
  std::ifstream f(fs::path(*entry) / "metrics.json", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  write_file_atomic((fs::path(cell_dir) / "metrics.json").string(), bytes);
  std::error_code ec;
  fs::last_write_time(fs::path(*entry) / "entry.json", fs::file_time_type::clock::now(), ec);
}

std::vector<CacheEntry> CellCache::list() const {
  std::vector<CacheEntry> out;
  std::error_code ec;
  if (!fs::is_directory(dir_, ec)) return out;
  for (const auto& e : fs::directory_iterator(dir_, ec)) {
    const std::string key = e.path().filename().string();
    if (!e.is_directory() || !is_key(key) || !find(key)) continue;
    const auto j = read_json(e.path() / "entry.json");
    CacheEntry c;
    c.key = key;
    c.path = e.path().string();
    c.suite = j.is_object() ? j.value("suite", "?") : "?";
    c.cell = j.is_object() ? j.value("cell", "?") : "?";
    c.stored = j.is_object() ? j.value("stored", "?") : "?";
    const auto t = fs::last_write_time(e.path() / "entry.json", ec);
    const auto sys = std::chrono::time_point_cast<std::chrono::seconds>(
        t - fs::file_time_type::clock::now() + std::chrono::system_clock::now());
    const std::time_t tt = std::chrono::system_clock::to_time_t(sys);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&tt));
    c.last_used = buf;
    c.bytes = tree_bytes(e.path());
    out.push_back(c);
  }
  std::sort(out.begin(), out.end(),
            [](const CacheEntry& a, const CacheEntry& b) { return a.last_used > b.last_used; });
  return out;
}

std::vector<CacheEntry> CellCache::gc(double older_than_days, uint64_t max_bytes,
                                      bool dry_run) const {
  std::vector<CacheEntry> removed;
  auto entries = list();  // most recently used first
  const std::string cutoff = [&] {
    if (older_than_days < 0) return std::string();
    const std::time_t t = std::time(nullptr) - static_cast<std::time_t>(older_than_days * 86400);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
    return std::string(buf);
  }();
  uint64_t kept = 0;
  for (const auto& e : entries) {
    const bool too_old = !cutoff.empty() && e.last_used < cutoff;
    const bool too_big = max_bytes > 0 && kept + e.bytes > max_bytes;
    if (too_old || too_big)
      removed.push_back(e);
    else
      kept += e.bytes;
  }
  std::error_code ec;
  if (!dry_run) {
    for (const auto& e : removed) fs::remove_all(e.path, ec);
    if (fs::is_directory(dir_, ec))
      for (const auto& e : fs::directory_iterator(dir_, ec)) {  // partial entries of dead processes
        const std::string name = e.path().filename().string();
        if (name.rfind(".partial-", 0) != 0) continue;
        const auto dash = name.rfind('-');
        const long pid = std::atol(name.c_str() + dash + 1);
        if (pid > 0 && !process_alive(pid)) fs::remove_all(e.path(), ec);
      }
  }
  return removed;
}

}  // namespace octb
