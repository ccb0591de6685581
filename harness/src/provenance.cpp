#include "octbench/provenance.h"

#include <unistd.h>

#include <chrono>
#include <ctime>
#include <fstream>
#include <thread>

#include <Eigen/Core>
#include <fmt/format.h>
#include <hdf5.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>
#include <zip.h>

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

nlohmann::json provenance(int threads, uint64_t seed, const std::string& device) {
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  unsigned maj = 0, min = 0, rel = 0;
  H5get_libversion(&maj, &min, &rel);
  nlohmann::json libs{
      {"libtorch", TORCH_VERSION},
      {"hdf5", fmt::format("{}.{}.{}", maj, min, rel)},
      {"eigen", fmt::format("{}.{}.{}", EIGEN_WORLD_VERSION, EIGEN_MAJOR_VERSION, EIGEN_MINOR_VERSION)},
      {"fmt", fmt::format("{}", FMT_VERSION)},
      {"nlohmann_json", fmt::format("{}.{}.{}", NLOHMANN_JSON_VERSION_MAJOR, NLOHMANN_JSON_VERSION_MINOR,
                                    NLOHMANN_JSON_VERSION_PATCH)},
      {"libzip", zip_libzip_version()},
  };
  return {{"octbench_version", octbench_version()},
          {"git_sha", git_sha()},
          {"build_type", OCTB_BUILD_TYPE},
          {"host", host},
          {"cpu", cpu_model()},
          {"cpu_count", std::thread::hardware_concurrency()},
          {"threads", threads},
          {"seed", seed},
          {"device", device},
          {"date", iso_time_now()},
          {"libraries", libs}};
}

}  // namespace octb
