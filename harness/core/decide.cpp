#include "octbench/decide.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <set>

#include "octbench/atomic_file.h"
#include "octbench/cell_seconds.h"
#include "octbench/error.h"
#include "octbench/findings.h"
#include "octbench/method.h"
#include "octbench/read_file.h"
#include "octbench/results.h"
#include "octbench/run_results.h"

namespace fs = std::filesystem;

namespace octb {
namespace {

const SuiteCell* find_cell(const Suite& s, const std::string& name) {
  for (const auto& c : s.cells)
    if (c.name == name) return &c;
  return nullptr;
}

// NAME-sK -> NAME-sSEED (load_suite names every seeded cell ...-s<seed>)
std::string with_seed(const std::string& name, uint64_t from, int64_t seed) {
  const std::string tail = fmt::format("-s{}", from);
  if (name.size() < tail.size() || name.compare(name.size() - tail.size(), tail.size(), tail))
    throw Error(fmt::format("--decide: cell '{}' does not end in its seed '{}'", name, tail));
  return name.substr(0, name.size() - tail.size()) + fmt::format("-s{}", seed);
}

SuiteCell seeded_copy(const SuiteCell& c, int64_t seed) {
  SuiteCell n = c;
  n.name = with_seed(c.name, c.train.seed, seed);
  n.train.seed = static_cast<uint64_t>(seed);
  return n;
}

bool is_seeded(const SuiteCell& c) {
  const MethodEntry* e = methods().find(c.method);
  return c.ensemble_of.empty() && (!e || e->seeded);
}

nlohmann::json to_json(const SequentialDesign& d) {
  return {{"max_seeds", d.max_seeds}, {"first_look", d.first_look},
          {"alpha", d.alpha},         {"rho", d.rho},
          {"futility", d.futility},   {"futility_from", d.futility_from}};
}

}  // namespace

std::string describe_course(const ClaimCourse& c, const SequentialDesign& d) {
  const auto& v = c.verdict;
  const std::string seeds =
      fmt::format("{} seed{}", c.seeds.size(), c.seeds.size() == 1 ? "" : "s");
  if (!c.targeted)
    return fmt::format("  {:<13} -> {:<12} {} seed{} (the suite's seeds; not targeted): {}",
                       c.before, c.before, v.seeds, v.seeds == 1 ? "" : "s", c.text);
  if (v.verdict == "continue" && v.level == 0)  // not looked at yet
    return fmt::format("  {:<13} -> {:<12} {}, no look yet (the first is at {} seeds){}: {}",
                       c.before, "undecided", seeds, d.first_look,
                       c.why.empty() ? "" : " (" + c.why + ")", c.text);
  return fmt::format(
      "  {:<13} -> {:<12} {}, mean difference {:.4g}, p {:.3g} at level {:.3g}{}: {}", c.before,
      v.verdict == "continue" ? "undecided" : v.verdict, seeds, v.mean, v.p, v.level,
      c.why.empty() ? "" : " (" + c.why + ")", c.text);
}

int decide_rounds_recorded(const std::string& out) {
  const nlohmann::json j = read_json_or_null((fs::path(out) / "decide.json").string());
  return j.is_object() && j.contains("rounds") && j["rounds"].is_array()
             ? static_cast<int>(j["rounds"].size())
             : 0;
}

void add_decided_cells(Suite& s, const std::string& out) {
  const fs::path file = fs::path(out) / "decide.json";
  if (!fs::exists(file)) return;
  const nlohmann::json j = read_json_or_null(file.string());
  if (!j.is_object() || !j.contains("rounds") || !j["rounds"].is_array())
    throw InputError(
        fmt::format("'{}' is not a decide.json written by `octbench run --decide` "
                    "(damaged?): remove it to run the suite's own seeds",
                    file.string()));
  for (const auto& round : j["rounds"])
    for (const auto& c : round.value("cells", nlohmann::json::array())) {
      const std::string name = c.value("name", ""), from = c.value("from", "");
      const int64_t seed = c.value("seed", int64_t{0});
      if (find_cell(s, name)) continue;
      const SuiteCell* t = find_cell(s, from);
      if (!t)
        throw InputError(fmt::format(
            "'{}' adds cell '{}' as a copy of '{}', which the suite does not have (the suite "
            "changed since --decide ran): run it into another --out",
            file.string(), name, from));
      SuiteCell n = seeded_copy(*t, seed);
      if (n.name != name)
        throw InputError(fmt::format("'{}': cell '{}' is not '{}' with seed {}", file.string(),
                                     name, from, seed));
      s.cells.push_back(std::move(n));
    }
}

namespace {

// A --decide run's state: its decide.json, and the look that judges every
// claim and records the next round.
class Decider {
 public:
  Decider(const Suite& suite, const RunRequest& base, const DecideOptions& o)
      : o_(o), file_(fs::path(base.out) / "decide.json") {
    if (o.design.max_seeds < o.design.first_look || o.design.first_look < 2)
      throw InputError(fmt::format("--max-seeds {} must be at least the first look ({} seeds)",
                                   o.design.max_seeds, o.design.first_look));
    record_ = read_json_or_null(file_.string());
    if (!record_.is_object())
      record_ = {{"schema_version", 1},
                 {"kind", "octbench.decide"},
                 {"suite", suite.name},
                 {"scale", base.scale},
                 {"rounds", nlohmann::json::array()}};
    record_["design"] = to_json(o.design);
    record_["budget_hours"] = o.budget_hours;
  }
  int rounds() const { return static_cast<int>(record_["rounds"].size()); }

  /// Judges every claim of `last`, fills `out` (claims, CPU hours), and
  /// records the next round in decide.json, its cells added to `suite`.
  /// Returns the added cells' names; none: every claim is decided or out of
  /// seeds or budget (decide.json then has its final courses).
  std::vector<std::string> look(Suite& suite, const RunOutcome& last, DecideOutcome& out);

  /// Records in decide.json why the run stopped without another look.
  void stop(const std::string& why) {
    record_["stopped"] = why;
    write_text_atomic(file_.string(), record_.dump(2) + "\n");
  }

 private:
  // the cells --decide added, with the claims each was added for
  std::map<std::string, std::set<std::string>> added_for() const {
    std::map<std::string, std::set<std::string>> m;
    for (const auto& round : record_["rounds"])
      for (const auto& c : round["cells"])
        for (const auto& t : c.value("claims", nlohmann::json::array()))
          m[c.value("name", "")].insert(t.get<std::string>());
    return m;
  }
  DecideOptions o_;
  fs::path file_;
  nlohmann::json record_;
};

std::vector<std::string> Decider::look(Suite& suite, const RunOutcome& last, DecideOutcome& out) {
  out.rounds = rounds();
  out.last = last;
  const RunRecord& run = last.run;
  std::map<std::string, const CellResult*> cells;
  for (const auto& c : run.cells) cells[c.name] = &c;
  const auto added = added_for();
  out.claims.clear();
  out.cpu_hours = 0;
  // training done for the added seeds: its process CPU time where the cell kept it, else its
  // active seconds; a cell the cell cache restored cost nothing here
  const auto trained_hours = [](const CellResult& c) {
    if (!c.cached_from.empty()) return 0.0;
    const auto cpu = cell_cpu_seconds(c);
    return (cpu ? *cpu : c.seconds) / 3600;
  };
  int64_t cpu_cells = 0, active_cells = 0;
  for (const auto& [name, claims] : added)
    if (auto it = cells.find(name); it != cells.end()) {
      const CellResult& c = *it->second;
      out.cpu_hours += trained_hours(c);
      if (c.cached_from.empty()) ++(cell_cpu_seconds(c) ? cpu_cells : active_cells);
    }
  record_.erase("stopped");
  if (!record_.contains("before") && run.findings) {
    record_["before"] = nlohmann::json::object();
    for (const auto& f : run.findings->findings) record_["before"][f.text] = f.verdict;
  }
  // each claim's sequential verdict, and what one more seed of it would cost
  struct Candidate {
    size_t claim;
    double cost_s, priority;
    std::vector<std::string> cells;  // the configurations' latest cells (seeded ones)
    int64_t seed;                    // the seed to add
  };
  std::vector<Candidate> next;
  if (run.findings)
    for (const auto& f : run.findings->findings) {
      ClaimCourse cc;
      cc.text = f.text;
      cc.before = record_["before"].value(f.text, f.verdict);
      std::vector<SeedDifference> sd = f.seeds;
      std::sort(sd.begin(), sd.end(), [](const auto& a, const auto& b) { return a.seed < b.seed; });
      std::vector<double> d;
      for (const auto& x : sd) {
        d.push_back(x.difference);
        cc.seeds.push_back(x.seed);
      }
      for (const auto& [name, claims] : added)
        if (claims.count(f.text))
          if (auto it = cells.find(name); it != cells.end())
            cc.cpu_hours += trained_hours(*it->second);
      if (d.empty()) {
        cc.verdict.verdict = f.verdict;  // not run
        cc.why = "no paired seeds";
        out.claims.push_back(cc);
        continue;
      }
      cc.verdict = sequential_verdict(d, o_.design);
      if (!o_.all_claims && cc.before != "inconclusive") {
        // decided by the suite's own seeds (or not run): no seeds added, its verdict stays
        cc.targeted = false;
        cc.verdict.verdict = cc.before;
        // the suite's own seeds: pairs of cells --decide did not add
        cc.verdict.seeds = static_cast<int>(std::count_if(sd.begin(), sd.end(), [&](const auto& x) {
          return !added.count(x.better_cell) && !added.count(x.worse_cell);
        }));
        cc.why = "not targeted: the suite's seeds decided it";
        out.claims.push_back(cc);
        continue;
      }
      if (cc.verdict.futile)
        cc.why = fmt::format("futile: conditional power {:.1f} % at {} seeds, below {:.0f} %",
                             100 * cc.verdict.conditional_power, cc.verdict.seeds,
                             100 * o_.design.futility);
      if (cc.verdict.verdict == "continue") {
        Candidate k{out.claims.size(), 0, 0, {}, 0};
        const auto& latest = sd.back();
        int64_t top = 0;
        for (const std::string& name : {latest.better_cell, latest.worse_cell}) {
          const SuiteCell* c = find_cell(suite, name);
          if (!c || !is_seeded(*c)) continue;  // a method without randomness pairs every seed
          k.cells.push_back(name);
          for (const auto& other : suite.cells)
            if (other.key == c->key)
              top = std::max<int64_t>(top, static_cast<int64_t>(other.train.seed));
        }
        k.seed = top + 1;
        k.cost_s = latest.better_seconds + latest.worse_seconds;
        const int64_t still =
            f.power && f.power->seeds > 0
                ? std::max<int64_t>(1, f.power->seeds - static_cast<int64_t>(d.size()))
                : o_.design.max_seeds;
        k.priority = std::max(k.cost_s, 1.0) * static_cast<double>(still);
        if (k.cells.empty())
          cc.why = "no seeded cell to add";
        else
          next.push_back(k);
      }
      out.claims.push_back(cc);
    }
  record_["claims"] = nlohmann::json::array();
  for (const auto& c : out.claims)
    record_["claims"].push_back({{"text", c.text},
                                 {"before", c.before},
                                 {"targeted", c.targeted},
                                 {"verdict", c.verdict.verdict},
                                 {"seeds", c.seeds},
                                 {"verdict_seeds", c.verdict.seeds},
                                 {"mean", c.verdict.mean},
                                 {"p", c.verdict.p},
                                 {"level", c.verdict.level},
                                 {"conditional_power", c.verdict.conditional_power},
                                 {"cpu_hours", c.cpu_hours},
                                 {"why", c.why}});
  record_["cpu_hours"] = out.cpu_hours;
  // how the hours were measured: cells with their training's CPU time, and cells from an
  // older octbench with active seconds only (which count a starved process as running)
  record_["hours_measured"] = {{"cpu_time_cells", cpu_cells}, {"active_time_cells", active_cells}};
  // the next round: the cheapest expected decisions first, within the budget
  std::sort(next.begin(), next.end(),
            [](const Candidate& a, const Candidate& b) { return a.priority < b.priority; });
  nlohmann::json round_cells = nlohmann::json::array();
  std::map<std::string, size_t> planned;  // new cell -> its entry in round_cells
  double spend = out.cpu_hours;
  for (const auto& k : next) {
    double cost = 0;
    for (const auto& name : k.cells)
      if (!planned.count(with_seed(name, find_cell(suite, name)->train.seed, k.seed)))
        cost += k.cost_s / static_cast<double>(k.cells.size()) / 3600;
    if (o_.budget_hours > 0 && spend + cost > o_.budget_hours) {
      out.claims[k.claim].why = "budget";
      record_["claims"][k.claim]["why"] = "budget";
      continue;
    }
    spend += cost;
    for (const auto& name : k.cells) {
      const SuiteCell& from = *find_cell(suite, name);
      const std::string nn = with_seed(name, from.train.seed, k.seed);
      if (find_cell(suite, nn)) continue;  // there already (a suite seed not yet paired)
      if (auto p = planned.find(nn); p != planned.end()) {
        round_cells[p->second]["claims"].push_back(out.claims[k.claim].text);
        continue;
      }
      planned[nn] = round_cells.size();
      round_cells.push_back(
          {{"name", nn}, {"from", name}, {"seed", k.seed}, {"claims", {out.claims[k.claim].text}}});
    }
  }
  std::vector<std::string> names;
  if (round_cells.empty()) {
    write_text_atomic(file_.string(), record_.dump(2) + "\n");
    return names;
  }
  // recorded before it runs: a resumed --decide (each --jobs child, each SLURM
  // array task) adds the same cells
  record_["rounds"].push_back({{"round", record_["rounds"].size() + 1}, {"cells", round_cells}});
  write_text_atomic(file_.string(), record_.dump(2) + "\n");
  for (const auto& c : round_cells) {
    suite.cells.push_back(
        seeded_copy(*find_cell(suite, c["from"].get<std::string>()), c["seed"].get<int64_t>()));
    names.push_back(suite.cells.back().name);
  }
  out.rounds = rounds();
  return names;
}

}  // namespace

DecideOutcome decide_suite(Suite& suite, const RunRequest& base, const DecideOptions& o,
                           RunSink& sink) {
  Decider decider(suite, base, o);
  DecideOutcome out;
  RunRequest r = base;
  r.suite = &suite;
  for (;;) {
    const RunOutcome last = run_suite(r, sink);
    r.resume = true;  // the next rounds keep what is done
    if (decider.look(suite, last, out).empty()) {
      // the reports again, with the last look's courses (decide.json) in them
      out.last.run = write_run_reports(base.out, last.run);
      return out;
    }
  }
}

DecideStep decide_step(Suite& suite, const RunRequest& gather, const DecideOptions& o,
                       RunSink& sink) {
  if (gather.mode != RunMode::gather)
    throw Error("decide_step: the request must gather (RunMode::gather)");
  Decider decider(suite, gather, o);
  DecideStep step;
  RunRequest r = gather;
  r.suite = &suite;
  const RunOutcome last = run_suite(r, sink);
  for (const auto& c : last.run.cells)
    if (!c.ok()) step.not_done.push_back(c.name);
  if (!step.not_done.empty()) {
    // a claim judged without a cell that failed or never ran would take the
    // wrong seeds: no look until they are done (submit --retry-failed)
    step.outcome.rounds = decider.rounds();
    step.outcome.last = last;
    decider.stop(fmt::format("{} cells not done", step.not_done.size()));
    return step;
  }
  step.added = decider.look(suite, last, step.outcome);
  step.outcome.last.run = write_run_reports(gather.out, last.run);  // with this look's courses
  return step;
}

namespace {

// "after" in words: the sequential verdict and why it stopped where undecided
std::string after_words(const nlohmann::json& c) {
  const std::string v = c.value("verdict", ""), why = c.value("why", "");
  if (!c.value("targeted", true)) return v + " (the suite's seeds; not targeted)";
  if (v == "continue")
    return why.empty() ? "undecided (run not finished)" : "undecided (" + why + ")";
  if (v == "inconclusive")
    return why.rfind("futile", 0) == 0 ? "inconclusive (futility stop)"
                                       : "inconclusive (at the most seeds)";
  return v;
}

}  // namespace

ResultTable decided_table(const std::vector<DecidedRun>& runs) {
  ResultTable t;
  t.title = "Claims decided with more seeds (run --decide)";
  t.header = {"suite",
              "finding",
              "before",
              "after",
              "seeds",
              "mean difference",
              "p (level)",
              "CPU h added",
              "cells still learning",
              "power, if undecided"};
  std::map<std::string, int> before, after;
  double hours = 0;
  for (const auto& r : runs) {
    std::map<std::string, const Finding*> by_text;
    for (const auto& f : r.findings.findings) by_text[f.text] = &f;
    hours += r.decide.value("cpu_hours", 0.0);
    for (const auto& c : r.decide.value("claims", nlohmann::json::array())) {
      const std::string text = c.value("text", "");
      const auto it = by_text.find(text);
      const Finding* f = it == by_text.end() ? nullptr : it->second;
      const bool pos = !f || f->metric == "position.mae";
      const auto num = [&](double v) { return fmt::format(pos ? "{:.2f}" : "{:.3f}", v); };
      const auto seeds = c.value("seeds", std::vector<int64_t>{});
      const int64_t used = c.value("verdict_seeds", static_cast<int64_t>(seeds.size()));
      const std::string v = c.value("verdict", "");
      const bool targeted = c.value("targeted", true);
      const bool looked = c.value("level", 0.0) > 0 && targeted;
      std::vector<std::string> row{r.suite, text, c.value("before", ""), after_words(c),
                                   std::to_string(used)};
      row.push_back(looked ? fmt::format("{} {}", num(c.value("mean", 0.0)), pos ? "µm" : "°")
                           : "");
      row.push_back(looked
                        ? fmt::format("{:.2g} ({:.2g})", c.value("p", 1.0), c.value("level", 0.0))
                    : targeted ? "no look yet"
                               : "");
      row.push_back(fmt::format("{:.2f}", c.value("cpu_hours", 0.0)));
      // the still-learning cells among the seeds the verdict rests on
      std::string learning;
      if (f) {
        std::set<std::string> cells, learning_cells;
        std::set<int64_t> counted(seeds.begin(),
                                  seeds.begin() + std::min<int64_t>(used, seeds.size()));
        for (const auto& sd : f->seeds)
          if (counted.count(sd.seed)) {
            cells.insert(sd.better_cell);
            cells.insert(sd.worse_cell);
          }
        for (const auto& s : f->still_learning)
          if (cells.count(s.cell)) learning_cells.insert(s.cell);
        learning = fmt::format("{} of {}", learning_cells.size(), cells.size());
        if (!learning_cells.empty() && (v == "reproduced" || v == "reversed"))
          t.notes.push_back(
              fmt::format("{}: {}: decided on cells still learning ({} of {} "
                          "cells: best validation epoch in the last 10 % of "
                          "their epochs, or a validation loss still falling)",
                          r.suite, text, learning_cells.size(), cells.size()));
      }
      row.push_back(learning);
      std::string power;
      if (v != "reproduced" && v != "reversed" && f && f->power) {
        power = power_statement(*f);
        if (const double cp = c.value("conditional_power", -1.0); cp >= 0)
          power += fmt::format("; conditional power {:.1f} %", 100 * cp);
      }
      row.push_back(power);
      ++before[c.value("before", "")];
      ++after[v == "continue" ? "undecided" : v];
      t.rows.push_back(std::move(row));
      t.bold.push_back(std::vector<bool>(t.header.size(), false));
    }
  }
  for (const auto& r : runs)
    if (!r.machines.empty()) {
      std::vector<std::string> parts;
      for (const auto& [m, n] : r.machines) parts.push_back(fmt::format("{} on {}", n, m));
      t.notes.push_back(fmt::format("{}: cells {}", r.suite, fmt::join(parts, "; ")));
    }
  for (const auto& r : runs) {
    const auto m = r.decide.value("hours_measured", nlohmann::json::object());
    const int64_t cpu = m.value("cpu_time_cells", int64_t{0}),
                  active = m.value("active_time_cells", int64_t{0});
    if (active > 0)
      t.notes.push_back(fmt::format(
          "{}: CPU h: the training's process CPU time for {} of the {} added cells trained; "
          "for the other {} (trained before octbench kept CPU time) their active seconds, "
          "which also count the time a process starved by other work waited, so those hours "
          "can exceed the CPU time",
          r.suite, cpu, cpu + active, active));
    else if (!r.decide.contains("hours_measured") && r.decide.value("cpu_hours", 0.0) > 0)
      t.notes.push_back(fmt::format(
          "{}: CPU h: active seconds of the added cells (a decide.json from before octbench "
          "kept CPU time; a process starved by other work counts as running)",
          r.suite));
  }
  const auto counts = [](std::map<std::string, int>& m) {
    return fmt::format("{} reproduced, {} reversed, {} inconclusive{}", m["reproduced"],
                       m["reversed"], m["inconclusive"],
                       m["undecided"] ? fmt::format(", {} undecided", m["undecided"]) : "");
  };
  t.notes.insert(
      t.notes.begin(),
      fmt::format("{} claims: before {}; after {}; {:.2f} CPU hours of added seeds. Before: the "
                  "fixed-seed verdict of the suite's own seeds; after: the sequential verdict "
                  "(alpha spending over seeds, with a futility stop; docs/findings.md); seeds: "
                  "those the verdict rests on; p at the look that decided, or the last, against "
                  "that look's level; power: the seeds the fixed-seed t-test at α 0.05 would "
                  "need (the sequential design, testing each look at a lower level, needs more)",
                  t.rows.size(), counts(before), counts(after), hours));
  return t;
}

}  // namespace octb
