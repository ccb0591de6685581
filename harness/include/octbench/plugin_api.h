// The external-plugin ABI. A plugin shared library exports exactly one
// extern "C" function named by OCTB_PLUGIN_ENTRY_POINT that returns an
// OctbPluginInfo. Registration happens only inside register_fn, after the
// loader has checked the API version: never from static initialisers.
//
//   extern "C" OCTB_PLUGIN_EXPORT OctbPluginInfo octbench_plugin_info() {
//     return {OCTB_PLUGIN_API_VERSION, "my_plugin", "1.0.0", &register_my_plugin};
//   }
#pragma once
#include <cstdint>

#define OCTB_PLUGIN_API_VERSION \
  6  // 2: parameter trees, Predictions, reporters take a RunRecord; 3: Reporter::tables;
     // 4: Network::honours_guided_backprop and notes, Method::guided_saliency and
     // to_torchscript, ArchitectureEntry::from_file; 5: MetricEntry::column,
     // MethodEntry::is_default, ReporterEntry::table_file; 6: Predictions::variances and
     // uncertainty, TrainData::loss
#define OCTB_PLUGIN_ENTRY_POINT "octbench_plugin_info"
#define OCTB_PLUGIN_EXPORT __attribute__((visibility("default")))

namespace octb {
class PluginRegistrar;
}

extern "C" {
struct OctbPluginInfo {
  uint32_t api_version;
  const char* name;
  const char* version;
  void (*register_fn)(octb::PluginRegistrar& registrar);
};
typedef OctbPluginInfo (*OctbPluginEntryFn)();
}
