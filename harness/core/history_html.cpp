// history.html: one chart per configuration × metric over the runs of a
// history (docs/nightly.md), regressions first. A self-contained page (inline
// SVG; no server, no network; a script only for the layout check).
#include <fmt/format.h>

#include <algorithm>
#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <numeric>
#include <set>

#include "octbench/history.h"
#include "octbench/html_report.h"

namespace octb {

namespace {

struct Point {
  size_t run;
  double mean, half;  // 95 % t half-width across seeds (0 with one seed)
};

Point point_of(size_t run, const std::vector<double>& v) {
  const double n = static_cast<double>(v.size());
  const double m = std::accumulate(v.begin(), v.end(), 0.0) / n;
  double half = 0;
  if (v.size() > 1) {
    double ss = 0;
    for (double x : v) ss += (x - m) * (x - m);
    const boost::math::students_t t(n - 1);
    half = boost::math::quantile(t, 0.975) * std::sqrt(ss / (n - 1)) / std::sqrt(n);
  }
  return {run, m, half};
}

}  // namespace

std::string history_html(const History& h, const DecisionOptions& o) {
  // the latest decision per configuration × metric, and the runs' own verdicts
  std::map<std::pair<std::string, std::string>, std::vector<std::string>> verdicts;
  std::map<std::pair<std::string, std::string>, SeriesDecision> latest;
  const std::vector<RunDecision> runs = decide_all(h, o);
  for (size_t i = 0; i < runs.size(); ++i)
    for (const auto& s : runs[i].series) {
      auto& v = verdicts[{s.label, s.metric}];
      v.resize(h.runs.size());
      v[i] = s.verdict;
      latest[{s.label, s.metric}] = s;
    }
  std::vector<std::pair<std::string, std::string>> order;
  for (const auto& [k, d] : latest) order.push_back(k);
  std::stable_sort(order.begin(), order.end(), [&](const auto& a, const auto& b) {
    return (latest[a].verdict == "regression") > (latest[b].verdict == "regression");
  });
  int regressed = 0;
  for (const auto& k : order) regressed += latest[k].verdict == "regression";

  std::string body;
  const HistoryRun* last = h.runs.empty() ? nullptr : &h.runs.back();
  body += fmt::format(
      "<h1>octbench nightly history</h1>\n<p>{} runs{}; {} configuration × metric series; "
      "<b>{}</b> regressed at the last run.</p>\n",
      h.runs.size(),
      last ? fmt::format(", the last {} ({}, {})", html_escape(last->id), html_escape(last->date),
                         html_escape(last->machine.value("cpu", std::string("?"))))
           : "",
      order.size(), regressed);
  body +=
      "<p class=note>Each point: a run's mean over its seeds, with the 95 % t-interval across "
      "seeds. Dashed line: the baseline run's mean. Red: a run judged a regression; green: an "
      "improvement. A grey bar: a new series (machine class or suite changed). An orange bar: "
      "the run at which a regression began (its step). The test and thresholds: "
      "docs/nightly.md.</p>\n";
  const double W = 760, H = 220, L = 70, R = 50, T = 30, B = 40;
  for (const auto& key : order) {
    const auto& [label, metric] = key;
    const SeriesDecision& d = latest[key];
    std::vector<Point> pts;
    for (size_t i = 0; i < h.runs.size(); ++i) {
      auto it = h.runs[i].values.find(label);
      if (it == h.runs[i].values.end() || !it->second.count(metric)) continue;
      pts.push_back(point_of(i, it->second.at(metric)));
    }
    if (pts.empty()) continue;
    double lo = 1e300, hi = -1e300;
    for (const auto& p : pts)
      lo = std::min(lo, p.mean - p.half), hi = std::max(hi, p.mean + p.half);
    if (hi - lo < 1e-12) hi = lo + 1;
    const double pad = 0.08 * (hi - lo);
    lo -= pad, hi += pad;
    const double n = std::max<double>(1, static_cast<double>(h.runs.size() - 1));
    auto X = [&](double i) { return L + (W - L - R) * (h.runs.size() == 1 ? 0.5 : i / n); };
    auto Y = [&](double v) { return T + (H - T - B) * (1 - (v - lo) / (hi - lo)); };
    const std::string unit = metric.rfind("orientation", 0) == 0 ? "°" : "µm";
    std::string svg = fmt::format(
        "<svg xmlns='http://www.w3.org/2000/svg' viewBox='0 0 {0} {1}' width='100%' role='img' "
        "aria-label='{2} {3} over runs'>",
        W, H, html_escape(label), html_escape(metric));
    svg += fmt::format("<rect x='{}' y='{}' width='{}' height='{}' fill='#fafafa' stroke='#ccc'/>",
                       L, T, W - L - R, H - T - B);
    for (int k = 0; k <= 4; ++k) {
      const double v = lo + (hi - lo) * k / 4.0;
      svg += fmt::format(
          "<line x1='{:.1f}' x2='{:.1f}' y1='{:.1f}' y2='{:.1f}' stroke='#eee'/><text x='{}' "
          "y='{:.1f}' font-size='11' text-anchor='end'>{:.4g}</text>",
          L, W - R, Y(v), Y(v), L - 6, Y(v) + 4, v);
    }
    svg += fmt::format(
        "<text x='14' y='{}' font-size='11' transform='rotate(-90 14 {})' "
        "text-anchor='middle'>{} ({})</text>",
        (T + H - B) / 2, (T + H - B) / 2, html_escape(metric), unit);
    // series starts and steps
    for (size_t i = 1; i < h.runs.size(); ++i)
      if (h.runs[i].series_key() != h.runs[i - 1].series_key())
        svg += fmt::format(
            "<line x1='{0:.1f}' x2='{0:.1f}' y1='{1}' y2='{2}' stroke='#999' stroke-width='3' "
            "opacity='0.5'><title>new series at {3}</title></line>",
            X(static_cast<double>(i) - 0.5), T, H - B, html_escape(h.runs[i].id));
    for (size_t i = 0; i < runs.size(); ++i)
      for (const auto& s : runs[i].series)
        if (s.label == label && s.metric == metric && !s.first_bad.empty() && i + 1 == runs.size())
          for (size_t q = 0; q < h.runs.size(); ++q)
            if (h.runs[q].id == s.first_bad)
              svg += fmt::format(
                  "<line x1='{0:.1f}' x2='{0:.1f}' y1='{1}' y2='{2}' stroke='#e67e00' "
                  "stroke-width='2'><title>the step: first bad {3}, last good {4}</title></line>",
                  X(static_cast<double>(q) - 0.5), T, H - B, html_escape(s.first_bad),
                  html_escape(s.last_good));
    // the baseline
    const std::string base = runs.back().baseline;
    for (const auto& p : pts)
      if (h.runs[p.run].id == base)
        svg += fmt::format(
            "<line x1='{}' x2='{}' y1='{:.1f}' y2='{:.1f}' stroke='#555' "
            "stroke-dasharray='5,4'><title>baseline {} {:.4g}</title></line>",
            L, W - R, Y(p.mean), Y(p.mean), html_escape(base), p.mean);
    std::string path;
    for (const auto& p : pts)
      path += fmt::format("{}{:.1f},{:.1f}", path.empty() ? "M" : " L", X(p.run), Y(p.mean));
    svg += fmt::format("<path d='{}' fill='none' stroke='#4a7ab5' stroke-width='1.2'/>", path);
    for (const auto& p : pts) {
      const auto& vv = verdicts[key];
      const std::string v = p.run < vv.size() ? vv[p.run] : "";
      const char* colour = v == "regression"    ? "#c0392b"
                           : v == "improvement" ? "#27ae60"
                                                : "#4a7ab5";
      if (p.half > 0)
        svg +=
            fmt::format("<line x1='{0:.1f}' x2='{0:.1f}' y1='{1:.1f}' y2='{2:.1f}' stroke='{3}'/>",
                        X(p.run), Y(p.mean - p.half), Y(p.mean + p.half), colour);
      svg += fmt::format(
          "<circle cx='{:.1f}' cy='{:.1f}' r='4' fill='{}'><title>{} ({}): {:.4g} {} ± {:.3g}, "
          "{}</title></circle>",
          X(p.run), Y(p.mean), colour, html_escape(h.runs[p.run].id),
          html_escape(h.runs[p.run].git_sha), p.mean, unit, p.half, v.empty() ? "-" : v);
    }
    // x labels: first, last and every k-th run
    const size_t every = std::max<size_t>(1, h.runs.size() / 8);
    for (size_t i = 0; i < h.runs.size(); ++i)
      if ((i % every == 0 && h.runs.size() - 1 - i >= every) || i + 1 == h.runs.size())
        svg += fmt::format(
            "<text x='{:.1f}' y='{}' font-size='10' text-anchor='middle'>{}</text>", X(i),
            H - B + 14,
            html_escape(h.runs[i].date.substr(5) + " " + h.runs[i].git_sha.substr(0, 7)));
    svg += "</svg>";
    std::string verdict = d.verdict;
    if (d.verdict == "regression")
      verdict = fmt::format(
          "<b class=bad>REGRESSION</b>: {:+.4g} {} against the reference {:.4g} "
          "(threshold {:.3g}, p {:.2g}); began at {} (last good {})",
          d.change, unit, d.reference_mean, d.threshold, d.p, html_escape(d.first_bad),
          html_escape(d.last_good.empty() ? "-" : d.last_good));
    else if (d.verdict == "same")
      verdict = fmt::format("same within noise: {:+.4g} {} (threshold {:.3g}, p {:.2g})", d.change,
                            unit, d.threshold, d.p);
    body += fmt::format("<section><h2>{} — {}</h2><p>{}</p><div class=figure>{}</div></section>\n",
                        html_escape(label), html_escape(metric), verdict, svg);
  }
  std::string table =
      "<h2>Runs</h2><div "
      "class=table-wrap><table><tr><th>run</th><th>date</th><th>commit</th><th>CPU</th><th>ISA</th>"
      "<th>threads</th><th>LibTorch</th><th>seeds</th><th>regressions</th></tr>\n";
  std::set<std::string> accepted;
  for (const auto& a : h.accepted) accepted.insert(a.run);
  for (size_t i = 0; i < h.runs.size(); ++i) {
    const auto& r = h.runs[i];
    std::string seeds;
    for (auto s : r.seeds) seeds += (seeds.empty() ? "" : ",") + std::to_string(s);
    table += fmt::format(
        "<tr><td>{}{}</td><td>{}</td><td>{}{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>"
        "{}</td><td>{}</td></tr>\n",
        html_escape(r.id), accepted.count(r.id) ? " (accepted)" : "", html_escape(r.date),
        html_escape(r.git_sha), r.dirty ? " (dirty)" : "",
        html_escape(r.machine.value("cpu", std::string("?"))),
        html_escape(r.machine.value("isa", std::string("?"))), r.machine.value("threads", 0),
        html_escape(r.machine.value("libtorch", std::string("?"))), seeds,
        runs[i].new_series && i > 0 ? "new series: " + html_escape(runs[i].why_new)
                                    : std::to_string(runs[i].regressions()));
  }
  table += "</table></div>\n";
  return "<!doctype html>\n<html lang=en><head><meta charset=utf-8><title>octbench nightly "
         "history</title>\n<style>body{font-family:sans-serif;max-width:820px;margin:1em "
         "auto;color:#222}h2{font-size:1.05em;margin:1.4em 0 .3em}.bad{color:#c0392b}.note{color:"
         "#555;font-size:.9em}table{border-collapse:collapse;font-size:.85em}td,th{border:1px "
         "solid #ddd;padding:2px 6px}.table-wrap{overflow-x:auto}</style></head><body>\n" +
         body + table + html_layout_check_script() + "</body></html>\n";
}

}  // namespace octb
