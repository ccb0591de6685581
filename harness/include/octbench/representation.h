// Representation plugins: turn a stored volume into a network input.
#pragma once
#include <torch/torch.h>

#include <array>
#include <functional>
#include <memory>

#include "octbench/registry.h"
#include "octbench/shape.h"

namespace octb {

/// Stored volume shape {Z, Y, X}, Z = depth along the beam.
using VolumeShape = std::array<int64_t, 3>;

/// Contract: compute() is pure and thread-safe; its output has exactly
/// output_shape(stored).sizes(), float32, values in [0, 1]. Mean subtraction
/// (fitted on the training split) is applied later by the method, not here.
class Representation {
 public:
  virtual ~Representation() = default;
  virtual InputShape output_shape(const VolumeShape& stored) const = 0;
  /// volume: uint8 [Z, Y, X] (contiguous, CPU).
  virtual torch::Tensor compute(const torch::Tensor& volume) const = 0;
};

struct RepresentationEntry : EntryBase {
  Layout layout = Layout::Volume;
  std::function<std::unique_ptr<Representation>(const Params&)> create;
};

Registry<RepresentationEntry>& representations();

std::unique_ptr<Representation> make_representation(
    const std::string& name, const std::map<std::string, ParamValue>& given = {});

template <class T>
RepresentationEntry make_representation_entry(const char* name, std::string origin) {
  RepresentationEntry e;
  e.name = name;
  e.help = T::help();
  e.params = T::params();
  e.layout = T::layout();
  e.create = [](const Params& p) { return std::unique_ptr<Representation>(new T(p)); };
  e.origin = std::move(origin);
  return e;
}

}  // namespace octb

#define OCTB_REGISTER_REPRESENTATION(Type, key)                                                \
  static const bool OCTB_UNIQUE(octb_repr_registered_) = ::octb::representations().add_static( \
      ::octb::make_representation_entry<Type>(key, OCTB_BUILTIN_ORIGIN))
