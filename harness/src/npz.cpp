#include "octbench/npz.h"

#include <zip.h>

#include <cstring>
#include <regex>

#include <fmt/format.h>

#include "octbench/error.h"

namespace octb {

int64_t NpyArray::count() const {
  int64_t n = 1;
  for (auto s : shape) n *= s;
  return n;
}

NpyArray parse_npy(const std::vector<uint8_t>& buf, const std::string& what) {
  auto bad = [&](const std::string& m) { return InputError(fmt::format("{}: {}", what, m)); };
  if (buf.size() < 10 || std::memcmp(buf.data(), "\x93NUMPY", 6) != 0) throw bad("not a .npy array (bad magic)");
  const int major = buf[6];
  size_t hlen, off;
  if (major == 1) { hlen = buf[8] | (buf[9] << 8); off = 10; }
  else if (major == 2 || major == 3) {
    if (buf.size() < 12) throw bad("truncated .npy header");
    hlen = buf[8] | (buf[9] << 8) | (buf[10] << 16) | (static_cast<size_t>(buf[11]) << 24); off = 12;
  } else throw bad(fmt::format("unsupported .npy version {}", major));
  if (off + hlen > buf.size()) throw bad("truncated .npy header");
  std::string h(reinterpret_cast<const char*>(buf.data() + off), hlen);
  static const std::regex re(
      R"(^\{\s*'descr'\s*:\s*'([<>|=][a-z][0-9]+)'\s*,\s*'fortran_order'\s*:\s*(True|False)\s*,\s*'shape'\s*:\s*\(([0-9,\s]*)\)\s*,?\s*\}\s*$)");
  std::smatch m;
  if (!std::regex_match(h, m, re)) throw bad(fmt::format("malformed .npy header '{}'", h));
  NpyArray a;
  a.descr = m[1];
  a.fortran_order = m[2] == "True";
  std::string dims = m[3];
  std::regex num("[0-9]+");
  for (auto it = std::sregex_iterator(dims.begin(), dims.end(), num); it != std::sregex_iterator(); ++it) {
    const auto v = std::stoll(it->str());
    if (v > (int64_t{1} << 32)) throw bad("implausible shape");
    a.shape.push_back(v);
  }
  const int64_t item = std::stoll(a.descr.substr(2));
  const int64_t need = a.count() * item;
  if (need > (int64_t{1} << 32)) throw bad("array too large");
  const size_t data_off = off + hlen;
  if (buf.size() - data_off != static_cast<size_t>(need))
    throw bad(fmt::format("holds {} data bytes, its header says {}", buf.size() - data_off, need));
  a.bytes.assign(buf.begin() + static_cast<std::ptrdiff_t>(data_off), buf.end());
  return a;
}

std::map<std::string, NpyArray> read_npz(const std::string& path, const std::vector<std::string>& names) {
  int err = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &err);
  if (!z) {
    zip_error_t ze;
    zip_error_init_with_code(&ze, err);
    std::string msg = zip_error_strerror(&ze);
    zip_error_fini(&ze);
    throw InputError(fmt::format("'{}': not a readable .npz archive ({})", path, msg));
  }
  std::map<std::string, NpyArray> out;
  try {
    for (const auto& n : names) {
      const std::string entry = n + ".npy";
      zip_stat_t st;
      if (zip_stat(z, entry.c_str(), 0, &st) != 0 || !(st.valid & ZIP_STAT_SIZE))
        throw InputError(fmt::format("'{}': array '{}' is missing (need: data, pos)", path, n));
      if (st.size > (uint64_t{1} << 32)) throw InputError(fmt::format("'{}': array '{}' is too large", path, n));
      std::vector<uint8_t> buf(st.size);
      zip_file_t* f = zip_fopen(z, entry.c_str(), 0);
      if (!f) throw InputError(fmt::format("'{}': cannot open '{}'", path, entry));
      const zip_int64_t got = zip_fread(f, buf.data(), st.size);
      zip_fclose(f);
      if (got != static_cast<zip_int64_t>(st.size))
        throw InputError(fmt::format("'{}': '{}' is truncated or corrupted", path, entry));
      out[n] = parse_npy(buf, fmt::format("'{}' array '{}'", path, n));
    }
  } catch (...) {
    zip_discard(z);
    throw;
  }
  zip_discard(z);
  return out;
}

}  // namespace octb
