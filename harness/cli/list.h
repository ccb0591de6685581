// `octbench list` (harness/cli/list.cpp).
#pragma once
#include <string>

namespace octb {

/// Prints the registered entries of one kind (all kinds when empty); returns the exit code.
int run_list(const std::string& kind, bool show_params, bool json, bool counts, bool flops);

}  // namespace octb
