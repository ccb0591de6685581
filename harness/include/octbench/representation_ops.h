// Tensor operations behind the built-in representations, public for plugins.
#pragma once
#include <torch/torch.h>

namespace octb {
/// uint8 [Z, Y, X] -> float32 [z, y, x] in [0, 1], area-averaged (adaptive average pooling).
torch::Tensor resample_volume(const torch::Tensor& volume_u8, int64_t z, int64_t y, int64_t x);
/// Maximum along `axis` of a float cube.
torch::Tensor max_projection(const torch::Tensor& cube, int64_t axis);
/// Index of the maximum along `axis`, divided by (size - 1): in [0, 1].
torch::Tensor argmax_depth(const torch::Tensor& cube, int64_t axis);
}  // namespace octb
