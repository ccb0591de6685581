#include "octbench/provenance.h"

#include <dlfcn.h>
#include <fmt/format.h>
#include <hdf5.h>
#include <torch/torch.h>
#include <unistd.h>
#include <zip.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <ctime>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "octbench/blas_threads.h"
#include "octbench/git_sha.h"
#include "octbench/version.h"

namespace octb {

std::string octbench_version() { return OCTB_VERSION_STRING; }
std::string git_sha() { return OCTB_GIT_SHA; }

std::string utc_now(const char* format) {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::strftime(buf, sizeof buf, format, &tm);
  return buf;
}

std::string iso_time_now() { return utc_now("%Y-%m-%dT%H:%M:%SZ"); }

static std::string cpu_model() {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("model name", 0) == 0) {
      auto p = line.find(':');
      if (p != std::string::npos) return line.substr(p + 2);
    }
  return "unknown";
}

// The instruction-set extensions that decide which kernels LibTorch and
// oneDNN run (and so the last digits of every result).
static std::vector<std::string> cpu_flags() {
  static const char* wanted[] = {"sse4_2",      "avx",      "avx2",     "fma",      "f16c",
                                 "avx512f",     "avx512bw", "avx512vl", "avx512dq", "avx512_vnni",
                                 "avx512_bf16", "avx_vnni", "amx_tile", "amx_bf16", "amx_int8"};
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  std::vector<std::string> out;
  while (std::getline(f, line))
    if (line.rfind("flags", 0) == 0) {
      std::istringstream words(line.substr(line.find(':') + 1));
      std::vector<std::string> have;
      for (std::string w; words >> w;) have.push_back(w);
      for (const char* x : wanted)
        if (std::find(have.begin(), have.end(), x) != have.end()) out.emplace_back(x);
      break;
    }
  return out;
}

// oneDNN's choice of kernels (dnnl_get_effective_cpu_isa), looked up at run
// time: a LibTorch without a shared oneDNN reports "unknown".
static std::string onednn_isa() {
  using Fn = int (*)();
  auto fn = reinterpret_cast<Fn>(dlsym(RTLD_DEFAULT, "dnnl_get_effective_cpu_isa"));
  if (!fn) return "unknown";
  switch (fn()) {
    case 0x1:
      return "sse41";
    case 0x3:
      return "avx";
    case 0x7:
      return "avx2";
    case 0x407:
      return "avx2_vnni";
    case 0x27:
      return "avx512_core";
    case 0x67:
      return "avx512_core_vnni";
    case 0xe7:
      return "avx512_core_bf16";
    case 0x3e7:
      return "avx512_core_amx";
    default:
      return fmt::format("0x{:x}", fn());
  }
}

std::string host_name() {
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  return host;
}

nlohmann::json provenance(int threads, uint64_t seed, const std::string& device) {
  const std::string host = host_name();
  unsigned maj = 0, min = 0, rel = 0;
  H5get_libversion(&maj, &min, &rel);
  nlohmann::json libs{
      {"libtorch", TORCH_VERSION},
      {"hdf5", fmt::format("{}.{}.{}", maj, min, rel)},
      {"eigen",
       fmt::format("{}.{}.{}", EIGEN_WORLD_VERSION, EIGEN_MAJOR_VERSION, EIGEN_MINOR_VERSION)},
      {"fmt", fmt::format("{}", FMT_VERSION)},
      {"nlohmann_json", fmt::format("{}.{}.{}", NLOHMANN_JSON_VERSION_MAJOR,
                                    NLOHMANN_JSON_VERSION_MINOR, NLOHMANN_JSON_VERSION_PATCH)},
      {"libzip", zip_libzip_version()},
  };
  return {{"octbench_version", octbench_version()},
          {"git_sha", git_sha()},
          {"build_type", OCTB_BUILD_TYPE},
          {"host", host},
          {"cpu", cpu_model()},
          {"cpu_flags", cpu_flags()},
          {"onednn_isa", onednn_isa()},
          {"cpu_count", std::thread::hardware_concurrency()},
          {"threads", threads},
          {"blas_threads", blas_threads()},  // 0: no OpenBLAS (blas_threads.h)
          {"seed", seed},
          {"device", device},
          {"date", iso_time_now()},
          {"libraries", libs}};
}

}  // namespace octb
