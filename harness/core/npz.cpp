#include "octbench/npz.h"

#include <fmt/format.h>
#include <zip.h>
#include <zlib.h>

#include <cctype>
#include <cstring>
#include <limits>

#include "octbench/error.h"

namespace octb {

int64_t NpyArray::count() const {
  int64_t n = 1;
  for (auto s : shape) n *= s;
  return n;
}

namespace {

// The header is a Python dict literal: {'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }
// A small recursive-descent reader of just that grammar, linear in the header's length.
struct HeaderParser {
  const std::string& h;
  size_t i = 0;
  const std::string& what;
  [[noreturn]] void bad(const std::string& m) const {
    throw InputError(fmt::format("{}: malformed .npy header ({} at character {})", what, m, i));
  }
  void ws() {
    while (i < h.size() && (h[i] == ' ' || h[i] == '\t' || h[i] == '\n' || h[i] == '\r')) ++i;
  }
  bool eat(char c) {
    ws();
    if (i < h.size() && h[i] == c) {
      ++i;
      return true;
    }
    return false;
  }
  void expect(char c) {
    if (!eat(c)) bad(fmt::format("expected '{}'", c));
  }
  std::string quoted() {
    ws();
    if (i >= h.size() || (h[i] != '\'' && h[i] != '"')) bad("expected a quoted string");
    const char q = h[i++];
    const size_t start = i;
    while (i < h.size() && h[i] != q) {
      if (h[i] == '\\' || static_cast<unsigned char>(h[i]) < 0x20 ||
          static_cast<unsigned char>(h[i]) > 0x7e)
        bad("unexpected character in a string");
      ++i;
    }
    if (i >= h.size()) bad("unterminated string");
    return h.substr(start, i++ - start);
  }
  bool boolean() {
    ws();
    if (h.compare(i, 4, "True") == 0) {
      i += 4;
      return true;
    }
    if (h.compare(i, 5, "False") == 0) {
      i += 5;
      return false;
    }
    bad("expected True or False");
  }
  std::vector<int64_t> tuple() {
    expect('(');
    std::vector<int64_t> dims;
    while (true) {
      ws();
      if (eat(')')) break;
      if (i >= h.size() || !std::isdigit(static_cast<unsigned char>(h[i])))
        bad("expected a dimension");
      int64_t v = 0;
      while (i < h.size() && std::isdigit(static_cast<unsigned char>(h[i]))) {
        v = v * 10 + (h[i++] - '0');
        if (v > (int64_t{1} << 32)) bad("implausible dimension");
      }
      if (dims.size() >= 16) bad("more than 16 dimensions");
      dims.push_back(v);
      if (eat(')')) break;
      expect(',');
    }
    return dims;
  }
};

}  // namespace

size_t parse_npy_header(const uint8_t* buf, size_t avail, NpyArray& a, const std::string& what) {
  auto bad = [&](const std::string& m) { return InputError(fmt::format("{}: {}", what, m)); };
  if (avail < 10 || std::memcmp(buf, "\x93NUMPY", 6) != 0)
    throw bad("not a .npy array (bad magic)");
  const int major = buf[6];
  size_t hlen, off;
  if (major == 1) {
    hlen = buf[8] | (buf[9] << 8);
    off = 10;
  } else if (major == 2 || major == 3) {
    if (avail < 12) throw bad("truncated .npy header");
    hlen = buf[8] | (buf[9] << 8) | (buf[10] << 16) | (static_cast<size_t>(buf[11]) << 24);
    off = 12;
  } else {
    throw bad(fmt::format("unsupported .npy version {}", major));
  }
  if (hlen > kMaxNpyHeaderBytes)
    throw bad(
        fmt::format("its .npy header claims {} bytes (at most {})", hlen, kMaxNpyHeaderBytes));
  if (off + hlen > avail) throw bad("truncated .npy header");
  const std::string h(reinterpret_cast<const char*>(buf + off), hlen);
  HeaderParser p{h, 0, what};
  bool have_descr = false, have_order = false, have_shape = false;
  p.expect('{');
  while (!p.eat('}')) {
    const std::string key = p.quoted();
    p.expect(':');
    if (key == "descr" && !have_descr) {
      a.descr = p.quoted();
      have_descr = true;
    } else if (key == "fortran_order" && !have_order) {
      a.fortran_order = p.boolean();
      have_order = true;
    } else if (key == "shape" && !have_shape) {
      a.shape = p.tuple();
      have_shape = true;
    } else {
      p.bad(fmt::format("unexpected or repeated key '{}'", key));
    }
    if (p.eat('}')) break;
    p.expect(',');
  }
  p.ws();
  if (p.i != h.size()) p.bad("text after the closing brace");
  if (!have_descr || !have_order || !have_shape)
    throw bad("malformed .npy header (it lacks 'descr', 'fortran_order' or 'shape')");
  const std::string& d = a.descr;
  if (d.size() < 3 || d.size() > 4 || std::string("<>|=").find(d[0]) == std::string::npos ||
      !std::islower(static_cast<unsigned char>(d[1])) ||
      !std::isdigit(static_cast<unsigned char>(d[2])) ||
      (d.size() == 4 && !std::isdigit(static_cast<unsigned char>(d[3]))))
    throw bad(fmt::format("unsupported dtype '{}'", d));
  const int64_t item = std::stoll(d.substr(2));
  int64_t need = item;
  for (auto s : a.shape) {
    if (s != 0 && need > kMaxNpyArrayBytes / s)
      throw bad(fmt::format("its array is larger than {} MiB", kMaxNpyArrayBytes >> 20));
    need *= s;
  }
  if (need > kMaxNpyArrayBytes)
    throw bad(fmt::format("its array is larger than {} MiB", kMaxNpyArrayBytes >> 20));
  return off + hlen;
}

static int64_t data_bytes(const NpyArray& a) { return a.count() * std::stoll(a.descr.substr(2)); }

NpyArray parse_npy(const std::vector<uint8_t>& buf, const std::string& what) {
  NpyArray a;
  const size_t data_off = parse_npy_header(buf.data(), buf.size(), a, what);
  const int64_t need = data_bytes(a);
  if (buf.size() - data_off != static_cast<size_t>(need))
    throw InputError(fmt::format("{}: holds {} data bytes, its header says {}", what,
                                 buf.size() - data_off, need));
  a.bytes.assign(buf.begin() + static_cast<std::ptrdiff_t>(data_off), buf.end());
  return a;
}

namespace {

struct Zip {
  zip_t* z = nullptr;
  ~Zip() {
    if (z) zip_discard(z);
  }
};
struct ZipFile {
  zip_file_t* f = nullptr;
  ~ZipFile() {
    if (f) zip_fclose(f);
  }
};

}  // namespace

static std::map<std::string, NpyArray> read_members(Zip& z, const std::string& path,
                                                    const std::vector<std::string>& names);

std::map<std::string, NpyArray> read_npz(const std::string& path,
                                         const std::vector<std::string>& names) {
  int err = 0;
  Zip z{zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &err)};
  if (!z.z) {
    zip_error_t ze;
    zip_error_init_with_code(&ze, err);
    std::string msg = zip_error_strerror(&ze);
    zip_error_fini(&ze);
    throw InputError(fmt::format("'{}': not a readable .npz archive ({})", path, msg));
  }
  return read_members(z, path, names);
}

std::map<std::string, NpyArray> read_npz_buffer(const void* data, size_t size,
                                                const std::string& name,
                                                const std::vector<std::string>& names) {
  zip_error_t ze;
  zip_error_init(&ze);
  zip_source_t* src = zip_source_buffer_create(data, size, 0, &ze);
  if (!src) {
    zip_error_fini(&ze);
    throw InputError(fmt::format("'{}': cannot read the buffer", name));
  }
  Zip z{zip_open_from_source(src, ZIP_RDONLY | ZIP_CHECKCONS, &ze)};
  if (!z.z) {
    zip_source_free(src);
    std::string msg = zip_error_strerror(&ze);
    zip_error_fini(&ze);
    throw InputError(fmt::format("'{}': not a readable .npz archive ({})", name, msg));
  }
  zip_error_fini(&ze);
  return read_members(z, name, names);
}

static std::map<std::string, NpyArray> read_members(Zip& z, const std::string& path,
                                                    const std::vector<std::string>& names) {
  std::map<std::string, NpyArray> out;
  for (const auto& n : names) {
    const std::string entry = n + ".npy";
    const std::string what = fmt::format("'{}' array '{}'", path, n);
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_stat(z.z, entry.c_str(), 0, &st) != 0 || !(st.valid & ZIP_STAT_SIZE))
      throw InputError(fmt::format("'{}': array '{}' is missing (need: data, pos)", path, n));
    if (!(st.valid & ZIP_STAT_CRC))
      throw InputError(fmt::format("{}: the archive gives no CRC-32 for it", what));
    ZipFile f{zip_fopen(z.z, entry.c_str(), 0)};
    if (!f.f)
      throw InputError(fmt::format("'{}': cannot open '{}' ({})", path, entry, zip_strerror(z.z)));
    auto read = [&](uint8_t* dst, uint64_t len) {
      uint64_t got = 0;
      while (got < len) {
        const zip_int64_t r = zip_fread(f.f, dst + got, len - got);
        if (r < 0)
          throw InputError(
              fmt::format("{}: '{}' is corrupted ({})", what, entry, zip_file_strerror(f.f)));
        if (r == 0) break;
        got += static_cast<uint64_t>(r);
      }
      return got;
    };
    // 1. the header alone (streamed: nothing is inflated beyond what it declares)
    std::vector<uint8_t> head(std::min<uint64_t>(st.size, kMaxNpyHeaderBytes + 12));
    if (read(head.data(), head.size()) != head.size())
      throw InputError(fmt::format("{}: '{}' is truncated or corrupted", what, entry));
    NpyArray a;
    const size_t data_off = parse_npy_header(head.data(), head.size(), a, what);
    const int64_t need = data_bytes(a);
    if (st.size != data_off + static_cast<uint64_t>(need))
      throw InputError(
          fmt::format("{}: the archive stores {} bytes for it, its .npy header declares {} + {}",
                      what, st.size, data_off, need));
    // 2. the data, straight into place
    a.bytes.resize(static_cast<size_t>(need));
    const size_t in_head = head.size() - data_off;
    std::memcpy(a.bytes.data(), head.data() + data_off, std::min<size_t>(in_head, a.bytes.size()));
    if (a.bytes.size() > in_head &&
        read(a.bytes.data() + in_head, a.bytes.size() - in_head) != a.bytes.size() - in_head)
      throw InputError(fmt::format("{}: '{}' is truncated or corrupted", what, entry));
    uint8_t extra;
    if (read(&extra, 1) != 0)  // also makes libzip check its CRC at the end of the member
      throw InputError(
          fmt::format("{}: '{}' holds more data than its header declares", what, entry));
    // 3. the CRC-32 of the member as a whole, checked here as well
    uLong crc = crc32(0L, Z_NULL, 0);
    crc = crc32(crc, head.data(), static_cast<uInt>(std::min<size_t>(head.size(), data_off)));
    for (size_t off = 0; off < a.bytes.size(); off += size_t{1} << 30)
      crc = crc32(crc, a.bytes.data() + off,
                  static_cast<uInt>(std::min(a.bytes.size() - off, size_t{1} << 30)));
    if (static_cast<uint32_t>(crc) != st.crc)
      throw InputError(fmt::format(
          "{}: fails its CRC-32 check (stored {:08x}, read {:08x}): the file is damaged; "
          "re-download it",
          what, st.crc, static_cast<uint32_t>(crc)));
    out[n] = std::move(a);
  }
  return out;
}

}  // namespace octb
