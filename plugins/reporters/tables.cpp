// Reporters: the run's comparison table as console text, Markdown, CSV, LaTeX
// or the canonical JSON. The best entry per dataset (lowest position MAE) is
// marked as in the paper: bold (Markdown, LaTeX) or '*' (console, CSV column).
// Besides the one-row-per-configuration table, a suite's [[tables]] come out
// in the paper's layouts (metric rows, one column per configuration value).
#include <fmt/format.h>

#include <algorithm>

#include "octbench/reporter.h"
#include "octbench/run_results.h"

namespace octb {
namespace {

// Column labels with the spanning header folded in ("Position 6D Label"), for
// formats without spanning cells.
std::vector<std::string> flat_header(const ResultTable& t) {
  std::vector<std::string> h = t.header;
  size_t c = 0;
  for (const auto& [label, n] : t.spans) {
    for (size_t k = 0; k < n && c < h.size(); ++k, ++c)
      if (!label.empty()) h[c] = label + " " + h[c];
  }
  return h;
}

struct Console : Reporter {
  static std::string help() { return "aligned text tables for a terminal"; }
  void report(const RunRecord& run, std::ostream& out) override {
    out << fmt::format("suite {} ({} cells)\n", run.suite.empty() ? "?" : run.suite,
                       run.cells.size());
    tables(all_tables(run), out);
  }
  void tables(const std::vector<ResultTable>& ts, std::ostream& out) override {
    for (const auto& t : ts) {
      std::vector<std::vector<std::string>> cells;
      for (size_t i = 0; i < t.rows.size(); ++i) {
        std::vector<std::string> r = t.rows[i];
        for (size_t j = 0; j < r.size(); ++j)
          if (t.bold[i][j]) r[j] = "*" + r[j];
        cells.push_back(r);
      }
      std::vector<size_t> w(t.header.size());
      auto len = [](const std::string& s) {  // display width: UTF-8 continuation bytes do not count
        size_t n = 0;
        for (unsigned char ch : s) n += (ch & 0xC0) != 0x80;
        return n;
      };
      for (size_t i = 0; i < w.size(); ++i) w[i] = len(t.header[i]);
      for (const auto& r : cells)
        for (size_t i = 0; i < r.size() && i < w.size(); ++i) w[i] = std::max(w[i], len(r[i]));
      auto line = [&](const std::vector<std::string>& r) {
        std::string s = " ";
        for (size_t i = 0; i < r.size(); ++i)
          s += " " + r[i] + std::string(w[i] - std::min(w[i], len(r[i])) + 1, ' ');
        while (!s.empty() && s.back() == ' ') s.pop_back();
        out << s << "\n";
      };
      out << "\n" << t.title << "\n";
      if (!t.spans.empty()) {
        std::string s = " ";
        size_t c = 0;
        for (const auto& [label, n] : t.spans) {
          size_t width = 0;
          for (size_t k = 0; k < n; ++k) width += w[c + k] + 2;
          c += n;
          s += " " + label + std::string(width - std::min(width, len(label)) - 1, ' ');
        }
        while (!s.empty() && s.back() == ' ') s.pop_back();
        out << s << "\n";
      }
      line(t.header);
      for (const auto& r : cells) line(r);
      for (const auto& n : t.notes)
        out << "  " << (n.rfind("bold:", 0) == 0 ? "*" + n.substr(5) : n) << "\n";
    }
  }
};

struct Markdown : Reporter {
  static std::string help() { return "GitHub Markdown tables"; }
  void report(const RunRecord& run, std::ostream& out) override { tables(all_tables(run), out); }
  void tables(const std::vector<ResultTable>& ts, std::ostream& out) override {
    bool first = true;
    for (const auto& t : ts) {
      if (!first) out << "\n";
      first = false;
      out << "**" << t.title << "**\n\n";
      const auto h = flat_header(t);
      out << "| " << fmt::format("{}", fmt::join(h, " | ")) << " |\n|";
      for (size_t i = 0; i < h.size(); ++i) out << "---|";
      out << "\n";
      for (size_t i = 0; i < t.rows.size(); ++i) {
        out << "|";
        for (size_t j = 0; j < t.rows[i].size(); ++j)
          out << " "
              << (t.bold[i][j] && !t.rows[i][j].empty() ? "**" + t.rows[i][j] + "**" : t.rows[i][j])
              << " |";
        out << "\n";
      }
      out << "\n";
      for (const auto& n : t.notes) out << "_" << n << "_\n";
    }
  }
};

struct Csv : Reporter {
  static std::string help() {
    return "comma-separated values, one row per configuration (the paper layouts are in the other "
           "formats)";
  }
  static std::string q(const std::string& s) {
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string o = "\"";
    for (char c : s) o += c == '"' ? std::string("\"\"") : std::string(1, c);
    return o + "\"";
  }
  // Each table as its header and rows, a blank line between tables (notes are not data).
  void tables(const std::vector<ResultTable>& ts, std::ostream& out) override {
    bool first = true;
    for (const auto& t : ts) {
      if (!first) out << "\n";
      first = false;
      std::string line;
      for (const auto& x : flat_header(t)) line += (line.empty() ? "" : ",") + q(x);
      out << line << "\n";
      for (const auto& r : t.rows) {
        line.clear();
        for (size_t j = 0; j < r.size(); ++j) line += (j ? "," : "") + q(r[j]);
        out << line << "\n";
      }
    }
  }
  void report(const RunRecord& run, std::ostream& out) override {
    auto t = result_table(run);
    std::vector<std::string> h = t.header;
    h.push_back("best");
    const size_t pos_mae = static_cast<size_t>(
        std::find(t.header.begin(), t.header.end(), "pos. MAE (µm)") - t.header.begin());
    std::string line;
    for (const auto& x : h) line += (line.empty() ? "" : ",") + q(x);
    out << line << "\n";
    for (size_t i = 0; i < t.rows.size(); ++i) {
      line.clear();
      for (const auto& x : t.rows[i]) line += (line.empty() ? "" : ",") + q(x);
      out << line << "," << (pos_mae < t.bold[i].size() && t.bold[i][pos_mae] ? "1" : "0") << "\n";
    }
  }
};

struct Latex : Reporter {
  static std::string help() {
    return "LaTeX tabulars (booktabs), spanning Position / Orientation headers";
  }
  static std::string esc(const std::string& s) {
    std::string o;
    for (char c : s) {
      if (c == '_' || c == '%' || c == '&' || c == '#') o += '\\';
      o += c;
    }
    size_t p;
    while ((p = o.find("±")) != std::string::npos) o.replace(p, std::string("±").size(), "$\\pm$");
    while ((p = o.find("µ")) != std::string::npos) o.replace(p, std::string("µ").size(), "$\\mu$");
    while ((p = o.find("°")) != std::string::npos)
      o.replace(p, std::string("°").size(), "$^\\circ$");
    while ((p = o.find("–")) != std::string::npos) o.replace(p, std::string("–").size(), "--");
    return o;
  }
  void report(const RunRecord& run, std::ostream& out) override { tables(all_tables(run), out); }
  void tables(const std::vector<ResultTable>& ts, std::ostream& out) override {
    bool first = true;
    for (const auto& t : ts) {
      if (!first) out << "\n";
      first = false;
      out << "% " << esc(t.title) << "\n";
      out << "\\begin{tabular}{" << std::string(t.header.size(), 'l') << "}\n\\toprule\n";
      if (!t.spans.empty()) {
        bool f = true;
        for (const auto& [label, n] : t.spans) {
          out << (f ? "" : " & ")
              << (label.empty() ? std::string(n > 1 ? std::string(n - 1, '&') : "")
                                : fmt::format("\\multicolumn{{{}}}{{c}}{{{}}}", n, esc(label)));
          f = false;
        }
        out << " \\\\\n";
      }
      for (size_t i = 0; i < t.header.size(); ++i) out << (i ? " & " : "") << esc(t.header[i]);
      out << " \\\\\n\\midrule\n";
      for (size_t i = 0; i < t.rows.size(); ++i) {
        for (size_t j = 0; j < t.rows[i].size(); ++j) {
          const std::string c = esc(t.rows[i][j]);
          out << (j ? " & " : "") << (t.bold[i][j] && !c.empty() ? "\\textbf{" + c + "}" : c);
        }
        out << " \\\\\n";
      }
      out << "\\bottomrule\n\\end{tabular}\n";
      // Notes (a findings table's summary line among them) as comments, like
      // the title: the tabular stays one to \input, the file keeps them.
      for (const auto& n : t.notes) {
        std::string line = n;
        std::replace(line.begin(), line.end(), '\n', ' ');
        out << "% " << line << "\n";
      }
    }
  }
};

struct Json : Reporter {
  static std::string help() { return "the canonical run JSON (schema_version 2)"; }
  void report(const RunRecord& run, std::ostream& out) override {
    out << to_json(run).dump(2) << "\n";
  }
  void tables(const std::vector<ResultTable>& ts, std::ostream& out) override {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& t : ts)
      a.push_back({{"title", t.title}, {"header", t.header}, {"rows", t.rows}, {"notes", t.notes}});
    out << nlohmann::json{{"kind", "octbench.tables"}, {"schema_version", 1}, {"tables", a}}.dump(2)
        << "\n";
  }
};

}  // namespace

OCTB_REGISTER_REPORTER(Console, "console", "txt");
OCTB_REGISTER_REPORTER(Markdown, "markdown", "md");
OCTB_REGISTER_REPORTER(Csv, "csv", "csv");
OCTB_REGISTER_REPORTER(Latex, "latex", "tex");
// run.json is this reporter's output already: no table.json beside it
static const bool json_registered = ::octb::reporters().add_static([] {
  ReporterEntry e;
  e.name = "json";
  e.help = Json::help();
  e.extension = "json";
  e.table_file = false;
  e.create = [] { return std::unique_ptr<Reporter>(new Json()); };
  e.origin = OCTB_BUILTIN_ORIGIN;
  return e;
}());

}  // namespace octb
