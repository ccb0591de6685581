// `octbench parity A B`: two runs of one suite differing in a training
// setting, compared configuration by configuration (octbench/parity.h).
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "test_util.h"

namespace fs = std::filesystem;
using octb_test::octbench;

namespace {

// two configurations, two seeds, a claim between them; scale `b` changes the
// learning rate only
std::string parity_suite() {
  return octb_test::tiny_suite_head("par", "seeds = [1, 2]\n") +
         "[[cells]]\ndataset = \"b\"\narchitecture = \"inception\"\n"
         "architecture_params = { width = 0.25 }\nrepresentation = [\"md\", \"m1\"]\n"
         "split = \"6d\"\n"
         "[[claims]]\ntext = \"MD beats M1\"\nbetter = { representation = \"md\" }\n"
         "worse = { representation = \"m1\" }\nmetric = \"position.mae\"\n"
         "[scales.b]\ntraining = { lr = 3e-3 }\n";
}

nlohmann::json read_json(const fs::path& p) {
  return nlohmann::json::parse(octb_test::read_file(p));
}

}  // namespace

TEST_CASE("parity compares two runs of a suite configuration by configuration",
          "[parity][suites]") {
  auto d = octb_test::scratch_dir("parity");
  std::ofstream(d / "s.toml") << parity_suite();
  const std::string run = "--threads 1 run " + (d / "s.toml").string() + " --jobs 1 --no-cache ";
  REQUIRE(octbench(run + "--out " + (d / "a").string()).rc == 0);
  REQUIRE(octbench(run + "--scale b --out " + (d / "b").string()).rc == 0);

  auto r = octbench("parity " + (d / "a").string() + " " + (d / "b").string() + " --json");
  INFO(r.output);
  REQUIRE(r.rc == 0);
  const auto j = nlohmann::json::parse(r.output);
  CHECK(j["kind"] == "octbench.parity");
  CHECK(j["training_differs"] == nlohmann::json({{"lr", {{"a", "0.0001"}, {"b", "0.003"}}}}));
  // 2 configurations x position and orientation
  REQUIRE(j["rows"].size() == 4);
  CHECK(j["only_a"].empty());
  CHECK(j["only_b"].empty());

  // the figures, by hand from the two run.json
  const auto position_mae = [&](const char* run) {
    std::map<std::string, double> m;  // cell name -> position MAE
    const auto j = read_json(d / run / "run.json");
    for (const auto& c : j["cells"])
      m[c["name"].get<std::string>()] = c["metrics"]["position"]["mae"]["mean"].get<double>();
    return m;
  };
  const auto mae_a = position_mae("a"), mae_b = position_mae("b");
  REQUIRE(mae_a.size() == 4);
  for (const auto& row : j["rows"]) {
    if (row["metric"] != "position.mae") continue;
    const std::string cfg = row["config"];
    CHECK(row["seeds"] == nlohmann::json({1, 2}));
    const double a1 = mae_a.at(cfg + "-s1"), a2 = mae_a.at(cfg + "-s2");
    const double b1 = mae_b.at(cfg + "-s1"), b2 = mae_b.at(cfg + "-s2");
    CHECK(row["a"]["mean"].get<double>() == Approx((a1 + a2) / 2));
    CHECK(row["b"]["mean"].get<double>() == Approx((b1 + b2) / 2));
    CHECK(row["difference"]["mean"].get<double>() == Approx(((b1 - a1) + (b2 - a2)) / 2));
    const double sd = std::abs(a1 - a2) / std::sqrt(2.0);  // the sample sd of two values
    CHECK(row["seed_sd"].get<double>() == Approx(sd));
    CHECK(row["ratio"].get<double>() ==
          Approx(std::abs(row["difference"]["mean"].get<double>()) / sd));
    CHECK(row["unit"] == "µm");
  }
  REQUIRE(j["claims"].size() == 1);
  CHECK(j["claims"][0]["text"] == "MD beats M1");
  CHECK(j["claims"][0]["changed"] == (j["claims"][0]["a"] != j["claims"][0]["b"]));
  CHECK(j["verdicts_changed"] == (j["claims"][0]["changed"].get<bool>() ? 1 : 0));

  // the tables name what differs and the summary
  auto t = octbench("parity " + (d / "a").string() + " " + (d / "b").string());
  REQUIRE(t.rc == 0);
  CHECK_THAT(t.output, Catch::Contains("Training settings that differ: lr 0.0001 → 0.003") &&
                           Catch::Contains("2 configurations compared") &&
                           Catch::Contains("Each claim's verdict in A and B"));
  auto md =
      octbench("parity " + (d / "a").string() + " " + (d / "b").string() + " --reporter markdown");
  REQUIRE(md.rc == 0);
  CHECK_THAT(md.output, Catch::Contains("| configuration |"));

  // a folder without run.json, and two runs with nothing in common: exit 2, named
  auto none = octbench("parity " + (d / "a").string() + " " + (d / "nothing").string());
  CHECK(none.rc == 2);
  CHECK_THAT(none.output, Catch::Contains("nothing") && Catch::Contains("has no run.json"));
  std::string other = parity_suite();
  other.replace(other.find("[\"md\", \"m1\"]"), 12, "\"m3\"");
  other.replace(other.find("[[claims]]"), std::string::npos, "");
  std::ofstream(d / "o.toml") << other;
  REQUIRE(octbench("--threads 1 run " + (d / "o.toml").string() + " --jobs 1 --no-cache --out " +
                   (d / "o").string())
              .rc == 0);
  auto disjoint = octbench("parity " + (d / "a").string() + " " + (d / "o").string());
  CHECK(disjoint.rc == 2);
  CHECK_THAT(disjoint.output, Catch::Contains("no configuration in common"));
}
