// The process-wide counts behind run_counters() (octbench/suite_run.h):
// private to the core, incremented where a dataset is opened and a method built.
#pragma once
#include <atomic>
#include <cstdint>

namespace octb::detail {
extern std::atomic<int64_t> datasets_opened, methods_built;
}  // namespace octb::detail
