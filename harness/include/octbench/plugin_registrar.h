// What a plugin's register_fn receives. Entries are collected first and
// committed only if none collides with an existing name, so a refused plugin
// leaves the registries as they were.
#pragma once
#include <string>
#include <vector>

#include "octbench/architecture.h"
#include "octbench/dataset_source.h"
#include "octbench/method.h"
#include "octbench/metric.h"
#include "octbench/plugin_api.h"
#include "octbench/reporter.h"
#include "octbench/representation.h"

namespace octb {

class PluginRegistrar {
 public:
  explicit PluginRegistrar(std::string origin) : origin_(std::move(origin)) {}

  void add(ArchitectureEntry e) {
    e.origin = origin_;
    architectures_.push_back(std::move(e));
  }
  void add(RepresentationEntry e) {
    e.origin = origin_;
    representations_.push_back(std::move(e));
  }
  void add(MethodEntry e) {
    e.origin = origin_;
    methods_.push_back(std::move(e));
  }
  void add(MetricEntry e) {
    e.origin = origin_;
    metrics_.push_back(std::move(e));
  }
  void add(ReporterEntry e) {
    e.origin = origin_;
    reporters_.push_back(std::move(e));
  }
  void add(DatasetSourceEntry e) {
    e.origin = origin_;
    sources_.push_back(std::move(e));
  }

  /// registrar.architecture<MyNet>("my_net")
  template <class T>
  void architecture(const char* name) {
    add(make_architecture_entry<T>(name, origin_));
  }
  template <class T>
  void representation(const char* name) {
    add(make_representation_entry<T>(name, origin_));
  }
  /// registrar.method<MyMethod>("my_method") (octbench/method.h: make_method_entry)
  template <class T>
  void method(const char* name) {
    add(make_method_entry<T>(name, origin_));
  }

  /// Checks every collected entry against the registries (and each other);
  /// returns the problems. Empty means commit() will succeed.
  std::vector<std::string> check() const;
  void commit();

 private:
  std::string origin_;
  std::vector<ArchitectureEntry> architectures_;
  std::vector<RepresentationEntry> representations_;
  std::vector<MethodEntry> methods_;
  std::vector<MetricEntry> metrics_;
  std::vector<ReporterEntry> reporters_;
  std::vector<DatasetSourceEntry> sources_;
};

}  // namespace octb
