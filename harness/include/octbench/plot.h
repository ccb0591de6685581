// Small SVG plots (training curves, comparison bar charts), viewable in any browser.
#pragma once
#include <string>
#include <vector>

namespace octb {

struct Series {
  std::string label;
  std::vector<double> x, y;
};

/// One panel of a bar chart: a bar per label with a ± error whisker.
struct BarPanel {
  std::string title, unit;  // e.g. "Position MAE", "µm"
  std::vector<std::string> labels;
  std::vector<double> value, error;  // value NaN: no bar (the cell is missing)
};

/// An SVG bar chart with its panels side by side (the paper's comparison
/// figures: position and orientation MAE with their standard deviations).
std::string svg_bar_chart(const std::string& title, const std::vector<BarPanel>& panels);

/// Writes an SVG with one line per series; `log_y` plots log10(y). Atomic.
void write_svg_plot(const std::string& path, const std::string& title, const std::string& x_label,
                    const std::string& y_label, const std::vector<Series>& series, bool log_y);

}  // namespace octb
