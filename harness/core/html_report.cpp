#include "octbench/html_report.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "octbench/cell_seconds.h"
#include "octbench/plot.h"
#include "octbench/read_file.h"
#include "octbench/run_plan.h"
#include "octbench/run_results.h"

namespace fs = std::filesystem;

namespace octb {
std::string html_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&':
        o += "&amp;";
        break;
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '"':
        o += "&quot;";
        break;
      default:
        o += c;
    }
  }
  return o;
}

namespace {

// A cell's text: a statistic over several seeds, "mean ± std [±ci]", puts its
// confidence interval on a line of its own, so that a table of many columns
// stays within the page.
std::string cell_html(const std::string& text) {
  const std::string e = html_escape(text);
  const auto at = e.find(" [±");
  return at == std::string::npos
             ? e
             : e.substr(0, at) + "<br><span class=\"ci\">" + e.substr(at + 1) + "</span>";
}

constexpr size_t kWrapAbove = 40;  // characters

std::string table_html(const ResultTable& t) {
  std::string h = "<h2>" + html_escape(t.title) + "</h2>\n<div class=\"table-wrap\"><table>\n";
  if (!t.spans.empty()) {
    h += "<tr>";
    for (const auto& [label, n] : t.spans)
      h += fmt::format("<th colspan=\"{}\" class=\"span\">{}</th>", n, html_escape(label));
    h += "</tr>\n";
  }
  h += "<tr>";
  for (const auto& c : t.header) h += "<th>" + html_escape(c) + "</th>";
  h += "</tr>\n";
  for (size_t i = 0; i < t.rows.size(); ++i) {
    h += "<tr>";
    for (size_t j = 0; j < t.rows[i].size(); ++j) {
      // a long text (a finding's claim) wraps, so the columns after it stay on the page; so
      // does a params cell, between its parameters and after a name's "="
      // ("uncertainty=<wbr>gaussian, depth=<wbr>16")
      std::string cls = t.bold[i][j] ? "best" : "";
      std::string text = cell_html(t.rows[i][j]);
      if (t.rows[i][j].size() > kWrapAbove) {
        cls += cls.empty() ? "text" : " text";
      } else if (j < t.header.size() && t.header[j] == "params") {
        cls += cls.empty() ? "params" : " params";
        for (size_t at = text.find('='); at != std::string::npos; at = text.find('=', at + 6))
          text.insert(at + 1, "<wbr>");
      }
      h += (cls.empty() ? std::string("<td>") : "<td class=\"" + cls + "\">") + text + "</td>";
    }
    h += "</tr>\n";
  }
  h += "</table></div>\n";
  for (const auto& n : t.notes) h += "<p class=\"note\">" + html_escape(n) + "</p>\n";
  return h;
}

}  // namespace

std::string html_report(const std::string& run_dir, const RunRecord& run) {
  std::string h = R"(<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>)" + html_escape(run.suite.empty() ? "octbench run" : run.suite) +
                  R"( - octbench report</title>
<style>
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; max-width: 1400px; }
table { border-collapse: collapse; margin: 0.5em 0 0.3em; font-size: 13px; }
.table-wrap { max-width: 100%; overflow-x: auto; }
th, td { border-bottom: 1px solid #ccc; padding: 3px 5px; text-align: left; white-space: nowrap; }
th { white-space: normal; vertical-align: bottom; }
td { vertical-align: top; }
td.text { white-space: normal; min-width: 16em; }
td.params { white-space: normal; }
span.ci { color: #666; font-size: 12px; }
th.span { text-align: center; border-bottom: 2px solid #888; }
td.best { font-weight: bold; }
td.failed { color: #b00; }
p.note { color: #555; font-size: 13px; margin: 0.2em 0; }
p.unfinished { background: #fff4d6; border-left: 4px solid #d9a400; padding: 0.4em 0.8em; }
.cells { display: flex; flex-wrap: wrap; gap: 1.2em; }
.cell { border: 1px solid #ddd; padding: 0.6em; width: 440px; }
.cell svg { width: 100%; height: auto; }
.figure svg { max-width: 100%; height: auto; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 12px; }
</style></head><body>
)";
  h += "<h1>" + html_escape(run.suite.empty() ? "run" : run.suite) + "</h1>\n";
  h += "<p>" + html_escape(run.description) + "</p>\n";
  // "paper" is the scale that changes nothing: the suite's settings as written (a suite
  // without [scales], such as suites/quick.toml, runs at it)
  h += fmt::format("<p>scale <b>{}</b>{}, shard {}, {} cells</p>\n",
                   html_escape(run.scale.empty() ? "?" : run.scale),
                   run.scale == "paper" ? " (the suite's settings as written)" : "",
                   html_escape(run.shard.empty() ? "1/1" : run.shard), run.cells.size());
  // run.json and this page are written after every cell: say when cells are to come
  if (const auto planned = planned_cell_names(run_dir); run.cells.size() < planned.size()) {
    std::set<std::string> have;
    for (const auto& c : run.cells) have.insert(c.name);
    std::vector<std::string> rest;
    for (const auto& c : planned)
      if (!have.count(c)) rest.push_back(html_escape(c));
    h += fmt::format(
        "<p class=\"unfinished\"><b>Not finished: {} of {} cells.</b> The tables and findings "
        "below cover those {} only; still to come: {}. <code>octbench status {}</code> says which "
        "are running.</p>\n",
        run.cells.size(), planned.size(), run.cells.size(), fmt::join(rest, ", "),
        html_escape(run_dir));
  }
  for (const auto& t : all_tables(run)) {
    h += table_html(t);
    if (!t.figure.empty())
      h += "<div class=\"figure\">" + svg_bar_chart(t.title, t.figure) + "</div>\n";
  }
  h += "<h2>Cells</h2>\n<div class=\"cells\">\n";
  for (const auto& c : run.cells) {
    h += "<div class=\"cell\"><h3>" + html_escape(c.name) + "</h3>\n";
    if (c.ok() && c.metrics) {
      const auto mae = [&](const char* part) {
        const MetricValue* v = c.metrics->find(part, "mae");
        return v ? v->mean : std::nan("");
      };
      // a cell restored from the cell cache took no time in this run; one that trained gives
      // its training time by the trainer's clock (a resumed cell's earlier parts included)
      const bool trained = c.summary.is_object() && c.summary.contains("seconds");
      const std::string took = !c.cached_from.empty() ? "from the cell cache"
                               : trained
                                   ? fmt::format("{:.0f} s of training", cell_training_seconds(c))
                                   : fmt::format("{:.0f} s", c.seconds);
      h += fmt::format("<p>position MAE {:.2f} µm, orientation MAE {:.3f}°, {}{}</p>\n",
                       mae("position"), mae("orientation"), took,
                       c.metrics->failures
                           ? fmt::format(", {} volumes failed to register", *c.metrics->failures)
                           : "");
    } else if (c.ok()) {
      h += fmt::format("<p>trained, not evaluated, {:.0f} s</p>\n", c.seconds);
    } else {
      h += "<p class=\"failed\">failed: " + html_escape(c.error.empty() ? "?" : c.error) + "</p>\n";
    }
    const auto embed = [&](const char* file) {
      const fs::path svg = c.dir(run_dir) / file;
      std::error_code ec;
      if (!fs::exists(svg, ec)) return false;
      std::string s = read_text(svg.string());
      const auto start = s.find("<svg");
      if (start == std::string::npos) return false;
      h += s.substr(start) + "\n";
      return true;
    };
    if (!embed("curves.svg"))
      h += "<p class=\"note\">no training curves (not a trained network, or not started)</p>\n";
    if (c.ok() && c.metrics && c.metrics->uncertainty) {
      const auto& u = *c.metrics->uncertainty;
      h += fmt::format("<p>uncertainty ({}): NLL {:.3f}, UCE ×100 {:.4f}", html_escape(u.kind),
                       u.nll, 100 * u.uce);
      if (u.sigma_scale && u.nll_scaled && u.uce_scaled)
        h += fmt::format("; σ-scaled (S = {:.3f}): NLL {:.3f}, UCE ×100 {:.4f}", *u.sigma_scale,
                         *u.nll_scaled, 100 * *u.uce_scaled);
      if (u.nll_aux && u.uce_aux)
        h += fmt::format("; aux (their auxiliary recalibration): NLL {:.3f}, UCE ×100 {:.4f}",
                         *u.nll_aux, 100 * *u.uce_aux);
      h += "</p>\n";
      // the calibration diagram and the rejection curve (run_cell.h, uncertainty_figures)
      embed("calibration.svg");
      embed("rejection.svg");
    }
    h += "</div>\n";
  }
  h += "</div>\n<h2>Provenance</h2>\n<pre>" + html_escape(run.provenance.dump(2)) + "</pre>\n";
  h += html_layout_check_script();
  h += "</body></html>\n";
  return h;
}

const char* html_layout_check_script() {
  return R"(<script>
if (location.hash === '#layout-check') {
  const problems = [];
  let charts = 0;
  document.querySelectorAll('.cell svg, .figure svg').forEach((svg, i) => {
    charts++;
    const box = svg.getBoundingClientRect(), card = svg.parentElement.getBoundingClientRect();
    if (box.left < card.left - 0.5 || box.right > card.right + 0.5 || box.top < card.top - 0.5 || box.bottom > card.bottom + 0.5)
      problems.push('chart ' + i + ' lies outside its container');
    const vb = svg.viewBox.baseVal;
    if (!vb || vb.width === 0) { problems.push('chart ' + i + ' has no viewBox'); return; }
    const c = svg.getBBox();
    if (c.x < vb.x - 1 || c.y < vb.y - 1 || c.x + c.width > vb.x + vb.width + 1 || c.y + c.height > vb.y + vb.height + 1)
      problems.push('chart ' + i + ' draws outside its viewBox');
  });
  document.querySelectorAll('.table-wrap').forEach((w, i) => {
    if (w.scrollWidth > w.clientWidth + 1)
      problems.push('table ' + i + ' is wider than the page (' + w.scrollWidth + ' px of ' + w.clientWidth + ')');
  });
  const pre = document.createElement('pre');
  pre.id = 'layout-check';
  pre.textContent = 'layout-check: ' + (problems.length ? problems.join('; ') : 'ok') + ', ' + charts + ' charts, ' +
                    document.querySelectorAll('table').length + ' tables';
  document.body.appendChild(pre);
}
</script>
)";
}

}  // namespace octb
