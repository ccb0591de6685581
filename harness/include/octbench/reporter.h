// Reporter plugins: render a run (the typed record) as a table format.
#pragma once
#include <functional>
#include <memory>
#include <ostream>

#include "octbench/registry.h"
#include "octbench/results.h"
#include "octbench/run_results.h"

namespace octb {

/// Contract: report() reads only the run record (aggregated: run.groups set;
/// run.findings set when the suite has claims; docs/results-format.md) and
/// writes one complete document to `out`. all_tables() (run_results.h) gives
/// the tables every built-in reporter renders.
///
/// tables() writes one complete document of the given tables alone, no run
/// around them: what `octbench findings` prints over several runs. A reporter
/// that does not override it throws InputError, which the command line shows.
class Reporter {
 public:
  virtual ~Reporter() = default;
  virtual void report(const RunRecord& run, std::ostream& out) = 0;
  virtual void tables(const std::vector<ResultTable>& tables, std::ostream& out);
};

struct ReporterEntry : EntryBase {
  std::string extension;  // file extension without dot ("md", "tex", ...)
  /// Written as RUN/table.EXTENSION beside run.json after every cell; false
  /// for a reporter whose output run.json already is (json).
  bool table_file = true;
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
