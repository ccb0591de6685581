// Where a result came from: recorded in every metrics.json and run.json.
#pragma once
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

namespace octb {

std::string octbench_version();  // "0.1.0"
/// This machine's host name (gethostname).
std::string host_name();
std::string git_sha();       // short SHA of the build, "-dirty" if uncommitted changes
std::string iso_time_now();  // UTC, "2026-12-14T16:45:19Z"
std::string utc_now(const char* strftime_format);  // UTC in any strftime format

/// {octbench_version, git_sha, host, cpu, cpu_count, threads, seed, date,
///  build_type, libraries: {libtorch, hdf5, eigen, fmt, ...}, device}
nlohmann::json provenance(int threads, uint64_t seed, const std::string& device = "cpu");

}  // namespace octb
