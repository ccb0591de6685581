// Reporter plugins: render a run (canonical JSON) as a table format.
#pragma once
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <ostream>

#include "octbench/registry.h"

namespace octb {

/// Contract: report() reads only the canonical run JSON (schema in
/// docs/results-format.md) and writes one complete document to `out`.
class Reporter {
 public:
  virtual ~Reporter() = default;
  virtual void report(const nlohmann::json& run, std::ostream& out) = 0;
};

struct ReporterEntry : EntryBase {
  std::string extension;  // file extension without dot ("md", "tex", ...)
  std::function<std::unique_ptr<Reporter>()> create;
};

Registry<ReporterEntry>& reporters();

}  // namespace octb

#define OCTB_REGISTER_REPORTER(Type, key, ext)                                                   \
  static const bool OCTB_UNIQUE(octb_reporter_registered_) = ::octb::reporters().add_static([] { \
    ::octb::ReporterEntry e;                                                                     \
    e.name = key;                                                                                \
    e.help = Type::help();                                                                       \
    e.extension = ext;                                                                           \
    e.create = [] { return std::unique_ptr<::octb::Reporter>(new Type()); };                     \
    e.origin = OCTB_BUILTIN_ORIGIN;                                                              \
    return e;                                                                                    \
  }())
