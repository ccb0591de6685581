#include "octbench/plot.h"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "octbench/atomic_file.h"

namespace octb {

static std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else
      o += c;
  }
  return o;
}

namespace {
// The attributes that fit `text` into `width` px: a smaller font than `size`
// (0.6 em a character, above sans-serif's average), down to 7 px, then squeezed
// to the width (textLength). Nothing when it fits at `size`.
std::string fit_text(const std::string& text, double width, double size) {
  size_t chars = 0;
  for (unsigned char ch : text) chars += (ch & 0xC0) != 0x80;  // UTF-8 code points
  const double need = 0.6 * static_cast<double>(std::max<size_t>(chars, 1));
  if (need * size <= width) return size == 12 ? "" : fmt::format(" font-size=\"{:g}\"", size);
  const double fs = std::max(7.0, width / need);
  std::string a = fmt::format(" font-size=\"{:.1f}\"", fs);
  if (need * fs > width)
    a += fmt::format(" textLength=\"{:.1f}\" lengthAdjust=\"spacingAndGlyphs\"", width);
  return a;
}
}  // namespace

std::string svg_bar_chart(const std::string& title, const std::vector<BarPanel>& panels) {
  const double PW = 380, H = 340, L = 64, R = 16, T = 46, B = 86;
  const double W = PW * static_cast<double>(std::max<size_t>(panels.size(), 1));
  static const char* colours[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                                  "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};
  const double room = W - 16;
  std::string svg = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"bars\" width=\"{0}\" height=\"{1}\" "
      "viewBox=\"0 0 {0} {1}\" font-family=\"sans-serif\" font-size=\"12\">\n"
      "<rect width=\"{0}\" height=\"{1}\" fill=\"white\"/>\n"
      "<text x=\"{2}\" y=\"18\" text-anchor=\"middle\"{4}>{3}</text>\n",
      W, H, W / 2, esc(title), fit_text(title, room, 14));
  for (size_t p = 0; p < panels.size(); ++p) {
    const auto& panel = panels[p];
    const double x0 = PW * static_cast<double>(p) + L, x1 = PW * static_cast<double>(p + 1) - R;
    double top = 0;
    for (size_t i = 0; i < panel.value.size(); ++i)
      if (std::isfinite(panel.value[i]))
        top = std::max(top, panel.value[i] + (std::isfinite(panel.error[i]) ? panel.error[i] : 0));
    if (top <= 0) top = 1;
    // a round tick step: 1, 2 or 5 times a power of ten, about 5 ticks
    const double raw = top / 5, mag = std::pow(10.0, std::floor(std::log10(raw)));
    const double step = raw / mag < 1.5   ? mag
                        : raw / mag < 3.5 ? 2 * mag
                        : raw / mag < 7.5 ? 5 * mag
                                          : 10 * mag;
    const double ymax = std::ceil(top / step) * step;
    auto py = [&](double y) { return H - B - y / ymax * (H - T - B); };
    svg += fmt::format("<text x=\"{}\" y=\"36\" text-anchor=\"middle\">{}</text>\n", (x0 + x1) / 2,
                       esc(panel.title + (panel.unit.empty() ? "" : " (" + panel.unit + ")")));
    for (double y = 0; y <= ymax + step * 1e-6; y += step) {
      svg += fmt::format(
          "<line x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"#ddd\"/>\n", x0,
          py(y), x1, py(y));
      svg += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\" text-anchor=\"end\">{:g}</text>\n",
                         x0 - 5, py(y) + 4, y);
    }
    svg += fmt::format(
        "<line x1=\"{0:.1f}\" y1=\"{1:.1f}\" x2=\"{0:.1f}\" y2=\"{2:.1f}\" stroke=\"#444\"/>\n", x0,
        py(0), py(ymax));
    const size_t n = panel.labels.size();
    const double slot = (x1 - x0) / static_cast<double>(std::max<size_t>(n, 1)), bw = slot * 0.6;
    for (size_t i = 0; i < n; ++i) {
      const double cx = x0 + slot * (static_cast<double>(i) + 0.5);
      // a label runs down-left from its anchor at 25°: it stays right of x = 0 and
      // above the chart's bottom edge
      const double fit =
          std::min((cx + 4) / std::cos(25 * M_PI / 180) - 2, (B - 20) / std::sin(25 * M_PI / 180));
      svg += fmt::format(
          "<text transform=\"translate({:.1f},{:.1f}) rotate(-25)\" "
          "text-anchor=\"end\"{}>{}</text>\n",
          cx + 4, H - B + 16, fit_text(panel.labels[i], fit, 12), esc(panel.labels[i]));
      if (i >= panel.value.size() || !std::isfinite(panel.value[i])) continue;
      const double v = panel.value[i], e = std::isfinite(panel.error[i]) ? panel.error[i] : 0;
      svg += fmt::format(
          "<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" fill=\"{}\"/>\n",
          cx - bw / 2, py(v), bw, py(0) - py(v), colours[i % 10]);
      if (e > 0) {
        const double lo = py(std::max(0.0, v - e)), hi = py(v + e);
        svg += fmt::format(
            "<path d=\"M{0:.1f},{1:.1f} V{2:.1f} M{3:.1f},{1:.1f} H{4:.1f} M{3:.1f},{2:.1f} "
            "H{4:.1f}\" "
            "stroke=\"#222\" fill=\"none\"/>\n",
            cx, lo, hi, cx - bw / 5, cx + bw / 5);
      }
      svg += fmt::format(
          "<text x=\"{:.1f}\" y=\"{:.1f}\" text-anchor=\"middle\" font-size=\"11\">{:.4g}</text>\n",
          cx, py(v + e) - 4, v);
    }
  }
  return svg + "</svg>\n";
}

void write_svg_plot(const std::string& path, const std::string& title, const std::string& x_label,
                    const std::string& y_label, const std::vector<Series>& series, bool log_y) {
  const double W = 720, H = 420, L = 70, R = 170, T = 40, B = 50;
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  auto ty = [&](double y) { return log_y ? std::log10(std::max(y, 1e-12)) : y; };
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.y[i])) continue;
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, ty(s.y[i]));
      y1 = std::max(y1, ty(s.y[i]));
    }
  if (!std::isfinite(x0)) {
    x0 = 0;
    x1 = 1;
    y0 = 0;
    y1 = 1;
  }
  if (x1 == x0) x1 = x0 + 1;
  if (y1 == y0) {
    y1 += 0.5;
    y0 -= 0.5;
  }
  auto px = [&](double x) { return L + (x - x0) / (x1 - x0) * (W - L - R); };
  auto py = [&](double y) { return H - B - (ty(y) - y0) / (y1 - y0) * (H - T - B); };
  static const char* colours[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                                  "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#637939"};
  std::string svg = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"curves\" width=\"{0}\" height=\"{1}\" "
      "viewBox=\"0 0 {0} {1}\" "
      "font-family=\"sans-serif\" font-size=\"12\">\n"
      "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{2}\" y=\"22\" "
      "font-size=\"15\">{3}</text>\n",
      W, H, L, esc(title));
  svg += fmt::format("<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n", L, H - B,
                     W - R, H - B);
  svg += fmt::format("<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n", L, T, L,
                     H - B);
  for (int i = 0; i <= 4; ++i) {
    const double yv = y0 + (y1 - y0) * i / 4;
    const double yy = H - B - (H - T - B) * i / 4.0;
    svg += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\n", L - 6, yy + 4,
                       log_y ? fmt::format("{:.2g}", std::pow(10, yv)) : fmt::format("{:.3g}", yv));
    svg += fmt::format("<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#ddd\"/>\n", L, yy,
                       W - R, yy);
  }
  // x ticks at round values (1, 2 or 5 times a power of ten); whole numbers when every x is one
  // (epochs)
  bool whole = true;
  for (const auto& s : series)
    for (double x : s.x) whole &= std::isfinite(x) && x == std::round(x);
  const double raw = (x1 - x0) / 5, mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = raw / mag < 1.5   ? mag
                : raw / mag < 3.5 ? 2 * mag
                : raw / mag < 7.5 ? 5 * mag
                                  : 10 * mag;
  if (whole) step = std::max(1.0, std::round(step));
  for (double xv = std::ceil(x0 / step - 1e-9) * step; xv <= x1 + step * 1e-9; xv += step)
    svg += fmt::format("<text x=\"{:.1f}\" y=\"{}\" text-anchor=\"middle\">{:g}</text>\n", px(xv),
                       H - B + 18, xv + 0.0);  // + 0.0: -0 is written as 0
  svg += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n", (L + W - R) / 2,
                     H - 12, esc(x_label));
  svg += fmt::format(
      "<text x=\"16\" y=\"{}\" transform=\"rotate(-90 16 {})\" text-anchor=\"middle\">{}</text>\n",
      (T + H - B) / 2, (T + H - B) / 2, esc(y_label + (log_y ? " (log)" : "")));
  for (size_t k = 0; k < series.size(); ++k) {
    const auto& s = series[k];
    std::string pts;
    for (size_t i = 0; i < s.x.size(); ++i)
      if (std::isfinite(s.y[i])) pts += fmt::format("{:.1f},{:.1f} ", px(s.x[i]), py(s.y[i]));
    const char* c = colours[k % 12];
    svg += fmt::format(
        "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.8\" points=\"{}\"/>\n", c, pts);
    svg += fmt::format(
        "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{}\" stroke-width=\"3\"/>"
        "<text x=\"{}\" y=\"{}\">{}</text>\n",
        W - R + 12, T + 10 + 18 * k, W - R + 32, T + 10 + 18 * k, c, W - R + 38, T + 14 + 18 * k,
        esc(s.label));
  }
  svg += "</svg>\n";
  write_text_atomic(path, svg);
}

}  // namespace octb
