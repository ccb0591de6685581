// A saliency map as HDF5: datasets "input" and "saliency" (float32, the
// method's input shape) and the attribute "octbench" (JSON: model, volume,
// network, guided). Written atomically (temporary file, fsync, rename).
#pragma once
#include <torch/torch.h>

#include <nlohmann/json.hpp>
#include <string>

namespace octb {

/// Writes `input` and `sal` with `attrs` to `path`; throws Error when the
/// write fails (a full disk), InputError when the file cannot be created.
void write_saliency_h5(const std::string& path, const torch::Tensor& input,
                       const torch::Tensor& sal, const nlohmann::json& attrs);

}  // namespace octb
