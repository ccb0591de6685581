// Deliberately broken plugins for the loader's refusal tests (built with one
// of OCTB_BAD_NO_ENTRY, OCTB_BAD_API, OCTB_BAD_COLLISION).
#include "octbench/plugin_api.h"

#if defined(OCTB_BAD_COLLISION)
#include "octbench/architecture.h"
#include "octbench/plugin_registrar.h"
namespace {
struct Fake {
  static std::string help() { return "collides with the built-in inception"; }
  static std::vector<octb::ParamSpec> params() { return {}; }
  static std::vector<octb::Layout> layouts() { return {octb::Layout::Volume}; }
  static std::shared_ptr<octb::Network> create(const octb::ArchitectureConfig&) { return nullptr; }
};
void reg(octb::PluginRegistrar& r) { r.architecture<Fake>("inception"); }
}  // namespace
extern "C" OCTB_PLUGIN_EXPORT OctbPluginInfo octbench_plugin_info() {
  return {OCTB_PLUGIN_API_VERSION, "collider", "0.1", &reg};
}
#elif defined(OCTB_BAD_API)
namespace {
void reg(octb::PluginRegistrar&) {}
}  // namespace
extern "C" OCTB_PLUGIN_EXPORT OctbPluginInfo octbench_plugin_info() {
  return {OCTB_PLUGIN_API_VERSION + 98, "from_the_future", "9.9", &reg};
}
#else  // OCTB_BAD_NO_ENTRY
extern "C" OCTB_PLUGIN_EXPORT int some_other_symbol() { return 42; }
#endif
