// `octbench cache ls|gc`: the cell cache shared across runs and suites
// (octbench/cell_cache.h, docs/cluster.md).
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <filesystem>

#include "octbench/cell_cache.h"
#include "octbench/cli.h"
#include "octbench/error.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

std::string human_bytes(uint64_t b) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  double v = static_cast<double>(b);
  int u = 0;
  while (v >= 1024 && u < 4) {
    v /= 1024;
    ++u;
  }
  return u == 0 ? fmt::format("{} B", b) : fmt::format("{:.1f} {}", v, units[u]);
}

uint64_t parse_bytes(const std::string& s) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  const std::string unit = end ? std::string(end) : "";
  double m = 1;
  if (unit == "K" || unit == "KiB")
    m = 1024.0;
  else if (unit == "M" || unit == "MiB")
    m = 1024.0 * 1024;
  else if (unit == "G" || unit == "GiB")
    m = 1024.0 * 1024 * 1024;
  else if (unit == "T" || unit == "TiB")
    m = 1024.0 * 1024 * 1024 * 1024;
  else if (!unit.empty() && unit != "B")
    m = -1;
  if (end == s.c_str() || m < 0 || !(v >= 0))
    throw InputError(fmt::format("--max-size '{}' must be a size like 500M, 20G or 1T", s));
  return static_cast<uint64_t>(v * m);
}

}  // namespace

OCTB_CLI_COMMAND(cache, "inspect (ls) or trim (gc) the cell cache shared across runs and suites")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string action, dir = default_cell_cache(), max_size;  // the folder `run` uses
    double older_than = -1;
    bool dry_run = false, json = false;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("action", a->action, "ls | gc")->required()->check(CLI::IsMember({"ls", "gc"}));
  sub.add_option("--cache", a->dir,
                 "the cache folder (default $OCTBENCH_CELL_CACHE, else results/cache/cells, as "
                 "for `run`)");
  sub.add_option("--older-than", a->older_than, "gc: remove entries unused for DAYS")
      ->check(CLI::NonNegativeNumber);
  sub.add_option("--max-size", a->max_size,
                 "gc: then remove the least recently used until the cache fits, e.g. 20G");
  sub.add_flag("--dry-run", a->dry_run, "gc: list what would be removed");
  sub.add_flag("--json", a->json, "ls: machine-readable output");
  return [a] {
    if (a->dir == "off")
      throw InputError(
          "the cell cache is off ($OCTBENCH_CELL_CACHE=off, or --cache off): name a folder with "
          "--cache DIR");
    const CellCache cache(a->dir);
    if (a->action == "ls") {
      const auto entries = cache.list();
      if (a->json) {
        nlohmann::json j = nlohmann::json::array();
        for (const auto& e : entries)
          j.push_back({{"key", e.key},
                       {"path", e.path},
                       {"suite", e.suite},
                       {"cell", e.cell},
                       {"stored", e.stored},
                       {"last_used", e.last_used},
                       {"bytes", e.bytes}});
        fmt::print("{}\n", j.dump(2));
        return 0;
      }
      uint64_t total = 0;
      size_t w = 4;
      for (const auto& e : entries) {
        total += e.bytes;
        w = std::max(w, e.cell.size());
      }
      fmt::print("{}: {} cells, {}\n", a->dir, entries.size(), human_bytes(total));
      if (!entries.empty())
        fmt::print("  {:<16}  {:<{}}  {:<12}  {:<20}  {:>9}\n", "key", "cell", w, "suite",
                   "last used", "size");
      for (const auto& e : entries)
        fmt::print("  {:<16}  {:<{}}  {:<12}  {:<20}  {:>9}\n", e.key, e.cell, w, e.suite,
                   e.last_used, human_bytes(e.bytes));
      return 0;
    }
    if (a->older_than < 0 && a->max_size.empty())
      throw InputError("cache gc needs --older-than DAYS and/or --max-size SIZE (what to keep)");
    const uint64_t max_bytes = a->max_size.empty() ? 0 : parse_bytes(a->max_size);
    if (!a->max_size.empty() && max_bytes == 0)
      throw InputError("--max-size 0 would empty the cache: remove the folder instead");
    const auto removed = cache.gc(a->older_than, max_bytes, a->dry_run);
    uint64_t freed = 0;
    for (const auto& e : removed) {
      freed += e.bytes;
      fmt::print("{} {}  {}  (last used {})\n", a->dry_run ? "would remove" : "removed", e.key,
                 e.cell, e.last_used);
    }
    fmt::print("{} {} cells, {}\n", a->dry_run ? "would free" : "freed", removed.size(),
               human_bytes(freed));
    return 0;
  };
}

}  // namespace octb
