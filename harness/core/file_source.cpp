// The "file" dataset source: [datasets.NAME] file = "x.h5" (or
// file = { path = "x.h5" }) names an existing octbench dataset. Nothing is
// written: the file is used where it is.
#include <fmt/format.h>

#include <filesystem>

#include "octbench/dataset.h"
#include "octbench/dataset_source.h"
#include "octbench/error.h"
#include "octbench/source_table.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

nlohmann::json resolve_file(const nlohmann::json& table, const DatasetSourceContext& ctx,
                            int64_t& volume_size, std::vector<ParamIssue>& issues) {
  SourceTable t(table, issues);
  std::string path = t.string("path", "");
  if (path.empty()) {
    t.issue("", fmt::format("dataset '{}': 'file' needs 'path'", ctx.dataset));
    return {{"path", path}};
  }
  if (!fs::path(path).is_absolute())
    path = (fs::path(ctx.suite_dir) / path).lexically_normal().string();
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    t.issue("path", fmt::format("dataset file '{}' does not exist", path));
  } else {
    try {
      volume_size = Dataset::open(path)->meta().shape[2];
    } catch (const InputError& e) {
      t.issue("path", e.what());
    }
  }
  return {{"path", path}};
}

DatasetSourceEntry file_source() {
  DatasetSourceEntry e;
  e.name = "file";
  e.help = "an existing octbench dataset file, used where it is (file = \"x.h5\")";
  e.what = "a dataset file";
  e.params = {ParamSpec::string("path", "", "the .h5 file (relative to the suite)")};
  e.resolve = resolve_file;
  e.existing = [](const nlohmann::json& s) { return s.at("path").get<std::string>(); };
  return e;
}

}  // namespace

OCTB_REGISTER_DATASET_SOURCE(file_source);

}  // namespace octb
