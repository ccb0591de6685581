// Reporters: the run's comparison table as console text, Markdown, CSV, LaTeX
// or the canonical JSON. The best entry per dataset (lowest position MAE) is
// marked as in the paper: bold (Markdown, LaTeX) or '*' (console, CSV column).
#include <algorithm>

#include <fmt/format.h>

#include "octbench/reporter.h"
#include "octbench/run_results.h"

namespace octb {
namespace {

struct Console : Reporter {
  static std::string help() { return "aligned text table for a terminal"; }
  void report(const nlohmann::json& run, std::ostream& out) override {
    auto t = result_table(run);
    std::vector<size_t> w(t.header.size());
    for (size_t i = 0; i < w.size(); ++i) w[i] = t.header[i].size();
    for (const auto& r : t.rows) for (size_t i = 0; i < r.size(); ++i) w[i] = std::max(w[i], r[i].size());
    auto line = [&](const std::vector<std::string>& r, bool star) {
      std::string s = star ? "* " : "  ";
      for (size_t i = 0; i < r.size(); ++i) s += fmt::format("{:<{}}  ", r[i], w[i]);
      out << s << "\n";
    };
    out << fmt::format("suite {} ({} cells)\n", run.value("suite", std::string("?")), run.at("cells").size());
    line(t.header, false);
    for (size_t i = 0; i < t.rows.size(); ++i) line(t.rows[i], t.best[i]);
    out << "* best position MAE per dataset; ± is the std over test samples (one seed) or across seeds with [95 % CI]\n";
  }
};

struct Markdown : Reporter {
  static std::string help() { return "GitHub Markdown table"; }
  void report(const nlohmann::json& run, std::ostream& out) override {
    auto t = result_table(run);
    out << "| " << fmt::format("{}", fmt::join(t.header, " | ")) << " |\n|";
    for (size_t i = 0; i < t.header.size(); ++i) out << "---|";
    out << "\n";
    for (size_t i = 0; i < t.rows.size(); ++i) {
      out << "|";
      for (size_t j = 0; j < t.rows[i].size(); ++j)
        out << " " << (t.best[i] && j == 5 ? "**" + t.rows[i][j] + "**" : t.rows[i][j]) << " |";
      out << "\n";
    }
  }
};

struct Csv : Reporter {
  static std::string help() { return "comma-separated values, one row per configuration"; }
  void report(const nlohmann::json& run, std::ostream& out) override {
    auto t = result_table(run);
    auto q = [](const std::string& s) { return s.find(',') == std::string::npos ? s : "\"" + s + "\""; };
    std::vector<std::string> h = t.header;
    h.push_back("best");
    std::string line;
    for (const auto& x : h) line += (line.empty() ? "" : ",") + q(x);
    out << line << "\n";
    for (size_t i = 0; i < t.rows.size(); ++i) {
      line.clear();
      for (const auto& x : t.rows[i]) line += (line.empty() ? "" : ",") + q(x);
      out << line << "," << (t.best[i] ? "1" : "0") << "\n";
    }
  }
};

struct Latex : Reporter {
  static std::string help() { return "LaTeX tabular (booktabs)"; }
  void report(const nlohmann::json& run, std::ostream& out) override {
    auto t = result_table(run);
    auto esc = [](std::string s) {
      std::string o;
      for (char c : s) {
        if (c == '_' || c == '%' || c == '&' || c == '#') o += '\\';
        o += c;
      }
      size_t p;
      while ((p = o.find("±")) != std::string::npos) o.replace(p, std::string("±").size(), "$\\pm$");
      while ((p = o.find("µ")) != std::string::npos) o.replace(p, std::string("µ").size(), "$\\mu$");
      while ((p = o.find("°")) != std::string::npos) o.replace(p, std::string("°").size(), "$^\\circ$");
      return o;
    };
    out << "\\begin{tabular}{" << std::string(t.header.size(), 'l') << "}\n\\toprule\n";
    for (size_t i = 0; i < t.header.size(); ++i) out << (i ? " & " : "") << esc(t.header[i]);
    out << " \\\\\n\\midrule\n";
    for (size_t i = 0; i < t.rows.size(); ++i) {
      for (size_t j = 0; j < t.rows[i].size(); ++j) {
        const std::string c = esc(t.rows[i][j]);
        out << (j ? " & " : "") << (t.best[i] && j == 5 ? "\\textbf{" + c + "}" : c);
      }
      out << " \\\\\n";
    }
    out << "\\bottomrule\n\\end{tabular}\n";
  }
};

struct Json : Reporter {
  static std::string help() { return "the canonical run JSON (schema_version 1)"; }
  void report(const nlohmann::json& run, std::ostream& out) override { out << run.dump(2) << "\n"; }
};

}  // namespace

OCTB_REGISTER_REPORTER(Console, "console", "txt");
OCTB_REGISTER_REPORTER(Markdown, "markdown", "md");
OCTB_REGISTER_REPORTER(Csv, "csv", "csv");
OCTB_REGISTER_REPORTER(Latex, "latex", "tex");
OCTB_REGISTER_REPORTER(Json, "json", "json");

}  // namespace octb
