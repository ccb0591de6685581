// Shapes of network inputs, shared by representations and architectures.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace octb {

/// How a network sees its input.
///  Volume: [C, D, H, W], 3x3x3 kernels (3D CNN on a volume).
///  Image:  [C, H, W],    3x3 kernels   (2D CNN on projections).
///  Slices: [C, D, H, W], 1x3x3 kernels (slice-wise "V. 2D" on a volume).
enum class Layout { Volume, Image, Slices };
const char* to_string(Layout l);

struct InputShape {
  Layout layout = Layout::Volume;
  int64_t channels = 1;
  std::vector<int64_t> spatial;  // {D, H, W} for Volume/Slices, {H, W} for Image
  /// [C, spatial...]
  std::vector<int64_t> sizes() const;
  std::string str() const;  // "1x16x64x64 (volume)"
};

}  // namespace octb
