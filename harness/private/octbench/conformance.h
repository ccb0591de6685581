// The conformance check every plugin passes, built-in or external:
// `octbench check-plugin LIB.so` runs it on what LIB.so registers, and
// tests/test_conformance.cpp runs it on the built-ins.
#pragma once
#include <string>
#include <vector>

namespace octb {

/// Checks every registered entry whose origin starts with `origin_prefix`
/// ("built-in", "plugin 'name'", or "" for all) and returns one line per
/// problem ("architecture 'x': ..."); empty when everything conforms.
///  - every entry: a name that is a plain identifier, one line of help, and
///    help text on every declared parameter;
///  - architectures: for each declared layout, built at width 0.25 for a
///    small input of that layout, a forward pass of 2 samples gives finite
///    [2, 3] outputs, the network has parameters, and forward accepts a batch
///    of 1 in eval mode;
///  - representations: on a 64³ volume, compute() returns a finite float
///    tensor of output_shape({64, 64, 64}) in the entry's layout;
///  - metrics: finite on random data, and 0 error (mae, rmse, mse-like) or
///    no failure on a perfect prediction;
///  - reporters: report() on an aggregated run without cells does not throw;
///  - dataset sources: resolve and write are set.
std::vector<std::string> check_conformance(const std::string& origin_prefix);

}  // namespace octb
