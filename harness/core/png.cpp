#include "octbench/png.h"

#include <fmt/format.h>
#include <png.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <filesystem>

#include "octbench/atomic_file.h"
#include "octbench/error.h"

namespace octb {

void write_png_rgb(const std::string& path, int64_t width, int64_t height,
                   const std::vector<uint8_t>& rgb) {
  if (static_cast<int64_t>(rgb.size()) != width * height * 3)
    throw Error("write_png_rgb: size mismatch");
  AtomicFile out(path);
  FILE* f = std::fopen(out.tmp_path().c_str(), "wb");
  if (!f) throw_write_error(path, errno);
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    const int e = errno ? errno : EIO;
    std::fclose(f);
    throw_write_error(path, e);
  }
  png_init_io(png, f);
  png_set_IHDR(png, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height), 8,
               PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int64_t y = 0; y < height; ++y)
    png_write_row(png, const_cast<png_bytep>(rgb.data() + y * width * 3));
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  const bool bad = std::fflush(f) != 0 || std::ferror(f);
  const int e = errno ? errno : EIO;
  if (std::fclose(f) != 0 || bad) throw_write_error(path, e);
  out.commit();
}

}  // namespace octb
