// PNG output (libpng), written atomically.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace octb {
/// rgb: height*width*3 bytes, row-major.
void write_png_rgb(const std::string& path, int64_t width, int64_t height,
                   const std::vector<uint8_t>& rgb);
}  // namespace octb
