// report.html: a run's tables, training curves and provenance in one file
// that a browser opens offline (no scripts, no external resources).
#pragma once
#include <string>

#include "octbench/results.h"

namespace octb {

/// Renders the aggregated `run` (with groups) found in `run_dir`: every table
/// of all_tables(), each cell's status, metrics and curves.svg (inlined), and
/// the provenance. Returns the HTML document.
std::string html_report(const std::string& run_dir, const RunRecord& run);

}  // namespace octb
