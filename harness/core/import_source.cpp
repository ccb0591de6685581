// The "import" dataset source: [datasets.NAME.import] in a suite
// (docs/suites.md) imports a directory of real .npz volumes.
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>

#include "octbench/dataset_source.h"
#include "octbench/import.h"
#include "octbench/source_table.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

nlohmann::json resolve_import(const nlohmann::json& table, const DatasetSourceContext& ctx,
                              int64_t& volume_size, std::vector<ParamIssue>& issues) {
  SourceTable t(table, issues);
  std::string dir = t.string("dir", "");
  if (ctx.dir)
    dir = *ctx.dir;
  else if (!dir.empty() && !fs::path(dir).is_absolute())
    dir = (fs::path(ctx.suite_dir) / dir).lexically_normal().string();
  std::error_code ec;
  if (dir.empty())
    t.issue("", fmt::format("dataset '{}': 'import' needs 'dir'", ctx.dataset));
  else if (!fs::is_directory(dir, ec))
    t.issue(
        "dir",
        fmt::format(
            "dataset '{}': import directory '{}' does not exist (set it with --dataset-dir {}=DIR)",
            ctx.dataset, dir, ctx.dataset));
  int64_t size = t.integer("size", 64);
  if (ctx.scale_size) size = *ctx.scale_size;
  if (size <= 0 || size > 512) t.issue("size", fmt::format("'size' {} must be in [1, 512]", size));
  std::array<double, 3> split{0.6, 0.2, 0.2};
  if (const auto* a = t.array("split")) {
    if (a->size() != 3)
      t.issue("split", "'split' must be [train, val, test] fractions");
    else
      for (size_t i = 0; i < 3; ++i) split[i] = (*a)[i].is_number() ? (*a)[i].get<double>() : -1;
    if (split[0] <= 0 || split[2] <= 0 || split[1] < 0)
      t.issue("split", "'split' fractions must be positive (val may be 0)");
  }
  volume_size = size;
  nlohmann::json s{{"dir", dir},
                   {"crop", t.integer("crop", 8)},
                   {"size", size},
                   {"split", split},
                   {"seed", t.integer("seed", 1)},
                   {"limit", t.integer("limit", 0)},
                   {"fov_mm", t.real("fov_mm", 3.0)}};
  if (ctx.scale_count) s["limit"] = *ctx.scale_count;
  return s;
}

// The directory's listing is part of the key: new files, new cache entry.
std::string import_listing(const nlohmann::json& s) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(s.at("dir").get<std::string>()))
    if (e.path().extension() == ".npz") names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  std::string text;
  for (const auto& n : names) text += n;
  return text;
}

void write_import(const std::string& dataset, const nlohmann::json& s, const std::string& path) {
  ImportOptions o(s.at("dir").get<std::string>(), path);
  o.crop = s.at("crop");
  const int64_t size = s.at("size");
  o.size = {size, size, size};
  o.split = s.at("split").get<std::array<double, 3>>();
  o.seed = s.at("seed");
  o.limit = s.at("limit");
  o.fov = s.at("fov_mm");
  fmt::print("importing dataset '{}' from {} ({}^3) into {}\n", dataset, o.dir, size, path);
  std::fflush(stdout);
  import_npz_dir(o);
}

DatasetSourceEntry import_source() {
  DatasetSourceEntry e;
  e.name = "import";
  e.help = "import a directory of real .npz volumes (docs/dataset-format.md)";
  e.what = "an imported dataset";
  e.params = {
      ParamSpec::string(
          "dir", "",
          "the .npz directory (relative to the suite; --dataset-dir NAME=DIR overrides)"),
      ParamSpec::integer("crop", 8, 0, 4096, "depth samples dropped at the top"),
      ParamSpec::integer("size", 64, 1, 512, "stored edge length (a scale may override it)"),
      ParamSpec::string("split", "[0.6, 0.2, 0.2]", "[train, val, test] fractions"),
      ParamSpec::integer("seed", 1, 0, int64_t{1} << 31, "split seed"),
      ParamSpec::integer("limit", 0, 0, int64_t{1} << 24,
                         "the first N files by name (0: all; a scale's count overrides)"),
      ParamSpec::real("fov_mm", 3.0, 0, 1000, "lateral and raw depth field of view, mm")};
  e.resolve = resolve_import;
  e.cache_key_extra = import_listing;
  e.write = write_import;
  return e;
}

}  // namespace

OCTB_REGISTER_DATASET_SOURCE(import_source);

}  // namespace octb
