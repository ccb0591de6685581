#include "octbench/representation_ops.h"

namespace octb {

torch::Tensor resample_volume(const torch::Tensor& volume_u8, int64_t z, int64_t y, int64_t x) {
  auto v = volume_u8.to(torch::kFloat32).div_(255.0f).unsqueeze(0).unsqueeze(0);
  if (v.size(2) != z || v.size(3) != y || v.size(4) != x)
    v = torch::adaptive_avg_pool3d(v, {z, y, x});
  return v.squeeze(0).squeeze(0).contiguous();
}

torch::Tensor max_projection(const torch::Tensor& cube, int64_t axis) {
  return std::get<0>(cube.max(axis));
}

torch::Tensor argmax_depth(const torch::Tensor& cube, int64_t axis) {
  const double n = static_cast<double>(cube.size(axis));
  return cube.argmax(axis).to(torch::kFloat32).div_(n > 1 ? n - 1 : 1.0);
}

}  // namespace octb
