// libFuzzer target: the model folder loader (docs/security.md). A valid tiny
// model folder is made at start-up; each input replaces one of its files
// (first byte: 0 method.json, 1 mean.pt, 2 network-0.pt, 3 network-1.pt; the
// rest is the content), the folder is loaded and, when it loads, used to
// predict a volume: an octb::InputError or a prediction, never a crash or an
// out-of-bounds read.
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/method.h"
#include "octbench/trainer.h"

namespace fs = std::filesystem;

namespace {
const char* kFiles[] = {"method.json", "mean.pt", "network-0.pt", "network-1.pt"};
std::string base, work, data;

void make_base() {
  const std::string root = "/dev/shm/octb-model-fuzz-" + std::to_string(getpid());
  base = root + "/base";
  work = root + "/run";
  data = root + "/d.h5";
  fs::remove_all(root);
  fs::create_directories(work + "/model");
  octb::DatasetMeta m;
  m.shape = {32, 32, 32};
  m.spacing_mm = {0.1, 0.1, 0.1};
  m.fov_mm = {3.2, 3.2, 3.2};
  m.marker = "B";
  {
    octb::DatasetWriter w(data, 6, m);
    std::vector<uint8_t> v(32 * 32 * 32);
    for (int i = 0; i < 6; ++i) {
      for (size_t k = 0; k < v.size(); ++k) v[k] = static_cast<uint8_t>((k * 7 + i * 13) % 256);
      w.write_volume(i, v.data());
    }
    w.set_poses(Eigen::MatrixXd::Random(6, 6));
    w.set_split("train", {0, 1, 2, 3});
    w.set_split("test", {4, 5});
    w.commit();
  }
  auto ds = octb::Dataset::open(data);
  auto method =
      octb::make_method("cnn", {{"architecture", octb::component("resnet_a", {{"width", 0.25}})},
                                {"representation", octb::component("vol", {{"size", int64_t{32}}})},
                                {"split", std::string("3d")}});
  octb::FitContext ctx;
  ctx.data = ds;
  ctx.train.max_epochs = 1;
  ctx.train.batch = 2;
  ctx.work_dir = root + "/fit";
  method->fit(ctx);
  method->save(base);
}
}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  make_base();
  // Seeds for the corpus: OCTBENCH_FUZZ_MODEL_SEEDS=DIR (or the older
  // OCTB_FUZZ_MODEL_SEEDS) writes one input per file.
  const char* seeds = std::getenv("OCTBENCH_FUZZ_MODEL_SEEDS");
  if (!seeds) seeds = std::getenv("OCTB_FUZZ_MODEL_SEEDS");
  if (seeds) {
    fs::create_directories(seeds);
    for (int k = 0; k < 4; ++k) {
      std::ifstream in(base + "/" + kFiles[k], std::ios::binary);
      std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      std::ofstream(std::string(seeds) + "/" + kFiles[k], std::ios::binary)
          << static_cast<char>(k) << bytes;
    }
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* input, size_t size) {
  if (size < 1) return 0;
  const int which = input[0] % 4;
  for (int k = 0; k < 4; ++k)
    fs::copy_file(base + "/" + kFiles[k], work + "/model/" + kFiles[k],
                  fs::copy_options::overwrite_existing);
  {
    std::ofstream out(work + "/model/" + kFiles[which], std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(input + 1), static_cast<std::streamsize>(size - 1));
  }
  try {
    auto method = octb::load_trained_method(work);
    auto ds = octb::Dataset::open(data);
    auto p = method->predict(*ds, {4});
    volatile double x = p.poses(0, 0);
    (void)x;
  } catch (const octb::InputError&) {
  }
  return 0;
}
