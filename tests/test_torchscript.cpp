// From and to PyTorch: the `torchscript` architecture (a network written in
// PyTorch, trained by octbench) and `octbench export` (a trained model as one
// TorchScript file, checked in a Python process without octbench). Python is
// Debian's /usr/bin/python3 with python3-torch (scripts/install-deps.sh).

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "octbench/architecture.h"
#include "octbench/method.h"
#include "octbench/param.h"
#include "octbench/run_results.h"
#include "test_util.h"

namespace fs = std::filesystem;
using octb_test::octbench;
using octb_test::run;

namespace {

const std::string kPython = "/usr/bin/python3";
const std::string kSrc = OCTB_TEST_SOURCE_DIR;

// plugins/examples/torchscript/make_net.py NET --input ... --outputs N --out PATH
std::string make_net(const fs::path& dir, const std::string& net, const std::string& input,
                     int outputs, const std::string& extra = "") {
  const auto out = dir / (net + "-" + std::to_string(outputs) + ".pt");
  if (fs::exists(out)) return out.string();
  const auto r =
      run(kPython + " " + kSrc + "/plugins/examples/torchscript/make_net.py " + net + " --input " +
          input + " --outputs " + std::to_string(outputs) + " " + extra + " --out " + out.string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  return out.string();
}

// A module scripted from Python source `body` (defining class Net), saved to dir/name.pt.
std::string script(const fs::path& dir, const std::string& name, const std::string& body) {
  const auto py = dir / (name + ".py"), out = dir / (name + ".pt");
  std::ofstream(py) << "import torch\nimport torch.nn as nn\nfrom typing import Tuple\n"
                    << body << "\ntorch.jit.save(torch.jit.script(Net()), '" << out.string()
                    << "')\n";
  const auto r = run(kPython + " " + py.string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  return out.string();
}

nlohmann::json json_of(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

const octb::InputShape kVol{octb::Layout::Volume, 1, {8, 32, 32}};

}  // namespace

TEST_CASE(
    "a TorchScript module from PyTorch: the built-in's parameters, PyTorch's names, "
    "seeded initialisation, train and eval mode",
    "[torchscript]") {
  const auto dir = octb_test::scratch_dir("torchscript-module");
  const auto file = make_net(dir, "inception3d", "1,8,32,32", 3, "--width 0.25");
  auto builtin = octb::make_network("inception", kVol, 3, {{"width", 0.25}});
  torch::manual_seed(1);
  auto net = octb::make_network("torchscript", kVol, 3, {{"file", file}});
  CHECK(octb::count_parameters(*net) == octb::count_parameters(*builtin));
  CHECK_FALSE(net->honours_guided_backprop());
  CHECK_THAT(net->notes(), Catch::Contains("torch.nn layers initialised from the seed"));

  std::set<std::string> names;
  for (const auto& p : net->named_parameters()) names.insert(p.key());
  CHECK(names.count("initial.stem.0.conv.weight"));
  CHECK(names.count("head.fc.bias"));
  std::set<std::string> buffers;
  for (const auto& b : net->named_buffers()) buffers.insert(b.key());
  CHECK(buffers.count("initial.stem.0.bn.running_mean"));

  SECTION("the seed draws the initial weights; init = \"file\" keeps the file's") {
    auto weight = [](octb::Network& n) {
      return n.named_parameters()["initial.stem.0.conv.weight"].detach().clone();
    };
    torch::manual_seed(2);
    auto other = octb::make_network("torchscript", kVol, 3, {{"file", file}});
    torch::manual_seed(1);
    auto again = octb::make_network("torchscript", kVol, 3, {{"file", file}});
    CHECK_FALSE(torch::equal(weight(*net), weight(*other)));
    CHECK(torch::equal(weight(*net), weight(*again)));
    torch::manual_seed(1);
    auto f1 =
        octb::make_network("torchscript", kVol, 3, {{"file", file}, {"init", std::string("file")}});
    torch::manual_seed(2);
    auto f2 =
        octb::make_network("torchscript", kVol, 3, {{"file", file}, {"init", std::string("file")}});
    CHECK(torch::equal(weight(*f1), weight(*f2)));
    CHECK_THAT(f1->notes(), Catch::Contains("the same for every seed"));
    torch::manual_seed(1);
    auto o = octb::make_network("torchscript", kVol, 3,
                                {{"file", file}, {"init", std::string("octbench")}});
    CHECK(weight(*o).abs().max().item<double>() <= 0.02 + 1e-7);  // truncated at 2 σ
  }

  SECTION("train() and eval() reach the module's BatchNorm; gradients reach every parameter") {
    auto x = torch::rand({2, 1, 8, 32, 32});
    auto rm = [&] { return net->named_buffers()["initial.stem.0.bn.running_mean"].clone(); };
    net->train();
    const auto before = rm();
    auto y = net->forward(x);
    CHECK_FALSE(torch::equal(before, rm()));  // batch statistics, running mean updated
    y.pow(2).sum().backward();
    for (const auto& p : net->named_parameters()) {
      INFO(p.key());
      REQUIRE(p.value().grad().defined());
    }
    net->eval();
    const auto frozen = rm();
    torch::NoGradGuard ng;
    auto a = net->forward(x), b = net->forward(x);
    CHECK(torch::equal(frozen, rm()));
    CHECK(torch::equal(a, b));
  }

  SECTION("the file's content is in the cell key") {
    const auto& e = octb::methods().at("cnn");
    auto resolved = octb::resolve_params_or_throw(
        e.params, {{"architecture", octb::component("torchscript", {{"file", file}})}}, "test");
    const auto h1 = octb::file_param_hashes(e.params, resolved);
    REQUIRE(h1.contains("architecture.file"));
    const auto copy = (dir / "copy.pt").string();
    fs::copy_file(file, copy);
    { std::ofstream(copy, std::ios::app) << "changed"; }
    resolved = octb::resolve_params_or_throw(
        e.params, {{"architecture", octb::component("torchscript", {{"file", copy}})}}, "test");
    CHECK(octb::file_param_hashes(e.params, resolved)["architecture.file"] !=
          h1["architecture.file"]);
  }
}

TEST_CASE("a TorchScript module that does not fit is refused with one line", "[torchscript]") {
  const auto dir = octb_test::scratch_dir("torchscript-refusals");
  const auto file = make_net(dir, "inception3d", "1,8,32,32", 3, "--width 0.25");
  auto refused = [](const std::map<std::string, octb::ParamValue>& p, const octb::InputShape& s,
                    int64_t outputs) {
    try {
      octb::make_network("torchscript", s, outputs, p);
    } catch (const octb::InputError& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  const octb::InputShape md{octb::Layout::Image, 2, {32, 32}};
  const auto wrong_layout = refused({{"file", file}}, md, 3);
  CHECK_THAT(wrong_layout,
             Catch::Contains("forward fails on the representation's 2x32x32 (image)"));
  CHECK_THAT(wrong_layout, Catch::Contains("expected input"));
  CHECK(wrong_layout.find('\n') == std::string::npos);
  CHECK_THAT(refused({{"file", file}}, kVol, 6),
             Catch::Contains("forward returns [2, 3]") && Catch::Contains("needs [2, 6]"));
  CHECK_THAT(refused({}, kVol, 3), Catch::Contains("needs 'file'"));
  CHECK_THAT(refused({{"file", (dir / "none.pt").string()}}, kVol, 3),
             Catch::Contains("does not exist"));
  const auto junk = (dir / "junk.pt").string();
  std::ofstream(junk) << "not a zip archive";
  CHECK_THAT(refused({{"file", junk}}, kVol, 3), Catch::Contains("is not a TorchScript module"));
  const auto empty = script(dir, "no_params", R"(
class Net(nn.Module):
    def forward(self, x):
        return x.mean(dim=(2, 3, 4)).repeat(1, 3)
)");
  CHECK_THAT(refused({{"file", empty}}, kVol, 3), Catch::Contains("has no parameters"));
  const auto tuple = script(dir, "tuple", R"(
class Net(nn.Module):
    def __init__(self):
        super().__init__()
        self.fc = nn.Linear(1, 3)
    def forward(self, x) -> Tuple[torch.Tensor, torch.Tensor]:
        y = self.fc(x.mean(dim=(2, 3, 4)))
        return y, y
)");
  CHECK_THAT(refused({{"file", tuple}}, kVol, 3), Catch::Contains("it must return one Tensor"));
  const auto tied = script(dir, "tied", R"(
class Net(nn.Module):
    def __init__(self):
        super().__init__()
        self.a = nn.Linear(3, 3)
        self.b = nn.Linear(3, 3)
        self.b.weight = self.a.weight
    def forward(self, x):
        return self.b(self.a(x.mean(dim=(2, 3, 4)).repeat(1, 3)))
)");
  CHECK_THAT(refused({{"file", tied}}, kVol, 3), Catch::Contains("tied weights"));
}

TEST_CASE(
    "a TorchScript architecture trains, resumes after SIGKILL to the same metrics, "
    "evaluates and gives plain-gradient saliency",
    "[torchscript][training]") {
  const auto dir = octb_test::scratch_dir("torchscript-train");
  const auto file = make_net(dir, "inception3d", "1,8,32,32", 3, "--width 0.25");
  const auto data = octb_test::small_dataset("torchscript-resume", 72, "48,12,12", 2);
  const std::string args = "--threads 1 train --dataset " + data +
                           " --architecture torchscript --arch-param file=" + file +
                           " --representation vol --split 3d --epochs 3 --lr 1e-3 --seed 3 --out ";
  const auto full = dir / "full";
  auto r = octbench(args + full.string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  CHECK_THAT(r.output, Catch::Contains("torchscript on vol input 1 x 8 x 32 x 32"));

  const auto killed = dir / "killed";
  octb_test::kill_when_exists(args + killed.string(), killed / "checkpoint-1.pt");
  REQUIRE(fs::exists(killed / "checkpoint-0.pt"));
  CHECK_FALSE(fs::exists(killed / "metrics.json"));
  auto resumed = octbench(args + killed.string() + " --resume");
  INFO(resumed.output);
  REQUIRE(resumed.rc == 0);
  CHECK(json_of(full / "metrics.json")["metrics"].dump() ==
        json_of(killed / "metrics.json")["metrics"].dump());

  auto ev = octbench("--threads 1 evaluate --model " + full.string() + " --dataset " + data);
  INFO(ev.output);
  CHECK(ev.rc == 0);
  auto sal = octbench("--threads 1 saliency --model " + full.string() + " --dataset " + data +
                      " --index 0 --out " + (dir / "saliency").string());
  INFO(sal.output);
  CHECK(sal.rc == 0);
  CHECK_THAT(sal.output, Catch::Contains("guided backpropagation cannot reach"));
  CHECK_THAT(sal.output, Catch::Contains("plain-gradient saliency"));
}

TEST_CASE(
    "a suite trains a TorchScript cell from a path relative to the suite file and pairs "
    "it in a finding",
    "[torchscript]") {
  const auto dir = octb_test::scratch_dir("torchscript-suite");
  fs::create_directories(dir / "suite" / "nets");
  make_net(dir / "suite" / "nets", "inception3d", "1,8,32,32", 6, "--width 0.25");
  const auto suite = dir / "suite" / "ts.toml";
  std::ofstream(suite) << R"(name = "ts"
seeds = [1, 2]
[training]
epochs = 1
[datasets.b]
simulate = { marker = "B", count = 40, split = [24, 8, 8], size = 32, seed = 1 }
[[cells]]
dataset = "b"
architecture = "inception"
representation = "vol"
split = "6d"
architecture_params = { width = 0.25 }
[[cells]]
dataset = "b"
architecture = { name = "torchscript", file = "nets/inception3d-6.pt" }
representation = "vol"
split = "6d"
[[claims]]
text = "built-in vs PyTorch Inception3D"
better = { architecture = "inception" }
worse = { architecture = "torchscript", "architecture.file" = "nets/inception3d-6.pt" }
)";
  // from another working folder: the path is the suite file's, not the caller's
  auto r = run("cd / && OCTBENCH_CELL_CACHE=off env -u OCTBENCH_PLUGIN_PATH " +
               std::string(OCTB_BINARY) + " --threads 1 run " + suite.string() +
               " --jobs 1 --out " + (dir / "run").string());
  INFO(r.output);
  REQUIRE(r.rc == 0);
  const auto j = json_of(dir / "run" / "run.json");
  int done = 0;
  for (const auto& c : j["cells"]) done += c["status"] == "ok";
  CHECK(done == 4);
  // tables name the file, matching takes its path
  const auto& key = j["cells"][2]["key"];
  CHECK(octb::key_display(key, "architecture.file") == "inception3d-6.pt");
  CHECK(octb::key_value(key, "architecture.file") ==
        (dir / "suite" / "nets" / "inception3d-6.pt").string());
  REQUIRE(j["findings"]["findings"].size() == 1);
  CHECK(j["findings"]["findings"][0]["seeds"].size() == 2);

  SECTION("a file that is not there is named at its line in the suite") {
    std::string text = octb_test::read_file(suite);
    text.replace(text.find("nets/inception3d-6.pt"), 21, "nets/missing.pt");
    std::ofstream(suite) << text;
    auto bad = octbench("run " + suite.string() + " --out " + (dir / "bad").string());
    CHECK(bad.rc == 2);
    CHECK_THAT(bad.output, Catch::Contains("ts.toml:") && Catch::Contains("nets/missing.pt"));
    CHECK_FALSE(fs::exists(dir / "bad"));
  }
}

TEST_CASE(
    "octbench export: one TorchScript file that Python runs to octbench's predictions "
    "(Vol, MD, a 3d split, a TorchScript architecture)",
    "[torchscript][export]") {
  const auto dir = octb_test::scratch_dir("torchscript-export");
  auto r = run(kPython + " " + kSrc + "/tests/python/make_npz.py " + (dir / "npz").string() +
               " --count 40 --size 32");
  REQUIRE(r.rc == 0);
  const auto data = (dir / "d.h5").string();
  r = octbench("import npz " + (dir / "npz").string() + " --out " + data +
               " --split 0.4,0.1,0.5 --size 32x32x32 --crop-depth 0");
  INFO(r.output);
  REQUIRE(r.rc == 0);
  const auto file = make_net(dir, "inception3d", "1,8,32,32", 6, "--width 0.25");
  const std::vector<std::pair<std::string, std::string>> models{
      {"vol-3d",
       "--architecture inception --arch-param width=0.25 --representation vol --split 3d"},
      {"md-6d", "--architecture inception --arch-param width=0.25 --representation md --split 6d"},
      {"torchscript-vol-6d", "--architecture torchscript --arch-param file=" + file +
                                 " --representation vol --split 6d"}};
  for (const auto& [name, flags] : models) {
    DYNAMIC_SECTION(name) {
      const auto m = dir / name;
      r = octbench("--threads 1 train --dataset " + data + " " + flags +
                   " --epochs 2 --lr 1e-3 --out " + m.string());
      INFO(r.output);
      REQUIRE(r.rc == 0);
      const auto csv = (m / "p.csv").string();
      r = octbench("--threads 1 evaluate --model " + m.string() + " --dataset " + data +
                   " --predictions " + csv);
      REQUIRE(r.rc == 0);
      const auto pt = (m / "model.pt").string();
      r = octbench("--threads 1 export --model " + m.string() + " --out " + pt);
      INFO(r.output);
      REQUIRE(r.rc == 0);
      CHECK_THAT(r.output, Catch::Contains("differs from the method by at most"));
      r = run(kPython + " " + kSrc + "/tests/python/check_export.py " + pt + " " +
              (dir / "npz").string() + " " + csv + " --volumes 20" +
              (name == "vol-3d" ? " --onnx " + (m / "network-0.onnx").string() : ""));
      INFO(r.output);
      CHECK(r.rc == 0);
      CHECK_THAT(r.output, Catch::Contains("check_export: 20 volumes"));
    }
  }
  SECTION("a folder without a model is refused") {
    r = octbench("export --model " + dir.string() + " --dataset " + data + " --out " +
                 (dir / "x.pt").string());
    CHECK(r.rc == 2);
    CHECK_THAT(r.output, Catch::Contains("holds no trained model"));
    CHECK_FALSE(fs::exists(dir / "x.pt"));
  }
}
