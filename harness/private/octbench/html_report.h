// report.html: a run's tables, training curves and provenance in one file
// that a browser opens offline (no external resources; a script runs only
// for its layout check).
#pragma once
#include <string>

#include "octbench/results.h"

namespace octb {

/// Renders the aggregated `run` (with groups) found in `run_dir`: every table
/// of all_tables(), each cell's status, metrics and curves.svg (inlined), and
/// the provenance. Returns the HTML document.
std::string html_report(const std::string& run_dir, const RunRecord& run);

/// `s` with & < > " escaped, for HTML text and attribute values.
std::string html_escape(const std::string& s);

/// The <script> that report.html and history.html end with: opened as
/// PAGE#layout-check, the page checks its own layout (every chart, an <svg>
/// in a `.cell` or `.figure`, inside its container and its content inside its
/// viewBox; no `.table-wrap` wider than the page) and writes the verdict into
/// <pre id="layout-check">, which scripts/browser-check.sh reads.
const char* html_layout_check_script();

}  // namespace octb
