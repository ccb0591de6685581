// `octbench parity A B`: two runs of one suite that differ in a training
// setting (bf16 against fp32), configuration by configuration and claim by
// claim (octbench/parity.h). Reads only; writes nothing.
#include "octbench/parity.h"

#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>

#include "octbench/cli.h"
#include "octbench/error.h"
#include "octbench/reporter.h"
#include "octbench/run_results.h"

namespace fs = std::filesystem;

namespace octb {

OCTB_CLI_COMMAND(parity,
                 "two runs of one suite that differ in a training setting (bf16 against fp32): "
                 "each configuration's MAE difference against the seed spread, each claim's "
                 "verdict in both (reads only)")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string a, b, reporter = "console";
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("a", a->a, "the reference run folder (fp32, say)")->required();
  sub.add_option("b", a->b, "the run folder compared with it (bf16, say)")->required();
  sub.add_option("--reporter", a->reporter, "table format (console, markdown, csv, latex, json)");
  sub.add_flag("--json", a->json,
               "the comparison as JSON (kind octbench.parity) in place of tables");
  return [a] {
    const auto& rep = reporters().at(a->reporter);  // an unknown name fails before any reading
    for (const auto& dir : {a->a, a->b}) {
      std::error_code ec;
      if (!fs::exists(fs::path(dir) / "run.json", ec))
        throw InputError(fmt::format(
            "'{}' has no run.json: give run folders written by `octbench run --out` (a run not "
            "finished: `octbench run ... --gather --out {}` writes it)",
            dir, dir));
    }
    const ParityReport r = compare_parity(read_run(a->a), a->a, read_run(a->b), a->b);
    if (a->json)
      std::cout << r.to_json().dump(2) << "\n";
    else
      rep.create()->tables(r.tables(), std::cout);
    return 0;
  };
}

}  // namespace octb
