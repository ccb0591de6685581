// Small SVG line plots (training curves), viewable in any browser.
#pragma once
#include <string>
#include <vector>

namespace octb {

struct Series {
  std::string label;
  std::vector<double> x, y;
};

/// Writes an SVG with one line per series; `log_y` plots log10(y). Atomic.
void write_svg_plot(const std::string& path, const std::string& title, const std::string& x_label,
                    const std::string& y_label, const std::vector<Series>& series, bool log_y);

}  // namespace octb
