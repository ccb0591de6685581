// HDF5 for the dataset reader and writer (h5_file.h).
#include "h5_file.h"

#include <fmt/format.h>
#include <zlib.h>

#include <algorithm>
#include <cstring>

#include "octbench/error.h"
#include "octbench/utf8.h"

namespace octb::h5 {

std::recursive_mutex& h5_mutex() {
  static std::recursive_mutex m;
  return m;
}

bool in_preflight_child = false;

// HDF5 closes every open file again at exit; a file whose close failed (a
// full disk) crashes that teardown (H5F__close_cb, HDF5 1.10.8). octbench
// closes its files itself, so the library's exit handler is switched off
// before the first HDF5 call of the process.
[[maybe_unused]] const bool hdf5_no_atexit = [] {
  H5dont_atexit();
  return true;
}();
void quiet_hdf5() {
  static bool done = false;
  if (!done) {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    done = true;
  }
}

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw InputError(fmt::format("dataset '{}': {}", path, what));
}

std::vector<hsize_t> dims_of(hid_t ds) {
  H5Handle space(H5Dget_space(ds), H5Sclose);
  int rank = H5Sget_simple_extent_ndims(space);
  if (rank < 0 || rank > 8) return {};
  std::vector<hsize_t> d(static_cast<size_t>(rank));
  H5Sget_simple_extent_dims(space, d.data(), nullptr);
  return d;
}

bool has_link(hid_t loc, const char* name) { return H5Lexists(loc, name, H5P_DEFAULT) > 0; }

std::string read_string_attr(hid_t obj, const char* name, const std::string& path, bool required) {
  if (H5Aexists(obj, name) <= 0) {
    if (required)
      fail(path,
           fmt::format("attribute '{}' is missing (not an octbench dataset, or an older schema)",
                       name));
    return "";
  }
  H5Handle a(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  H5Handle t(H5Aget_type(a), H5Tclose);
  if (H5Tget_class(t) != H5T_STRING)
    fail(path, fmt::format("attribute '{}' must be a string", name));
  if (H5Tis_variable_str(t) !=
      0)  // read through HDF5's global heap, where a damaged index hangs libhdf5 1.10.8
    fail(path, fmt::format("attribute '{}' is a variable-length string: refused (octbench writes "
                           "fixed-length strings; "
                           "re-create the file with `octbench simulate` or `octbench import`)",
                           name));
  size_t n = H5Tget_size(t);
  if (n > (1u << 24)) fail(path, fmt::format("attribute '{}' is implausibly large", name));
  std::string out(n, '\0');
  if (H5Aread(a, t, out.data()) < 0) fail(path, fmt::format("attribute '{}' cannot be read", name));
  out.resize(strnlen(out.c_str(), n));
  if (!is_valid_utf8(out)) fail(path, fmt::format("attribute '{}' is not valid UTF-8", name));
  return out;
}

std::vector<double> read_double_attr(hid_t obj, const char* name, size_t n,
                                     const std::string& path) {
  if (H5Aexists(obj, name) <= 0) fail(path, fmt::format("attribute '{}' is missing", name));
  H5Handle a(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  H5Handle space(H5Aget_space(a), H5Sclose);
  if (H5Sget_simple_extent_npoints(space) != static_cast<hssize_t>(n))
    fail(path, fmt::format("attribute '{}' must have {} values", name, n));
  std::vector<double> v(n);
  if (H5Aread(a, H5T_NATIVE_DOUBLE, v.data()) < 0)
    fail(path, fmt::format("attribute '{}' cannot be read", name));
  return v;
}

void check_write(herr_t rc, const std::string& path, const char* what) {
  if (rc < 0) throw Error(fmt::format("dataset '{}': writing {} failed (disk full?)", path, what));
}

void write_string_attr(hid_t obj, const char* name, const std::string& value,
                       const std::string& path) {
  H5Handle t(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(t, std::max<size_t>(1, value.size()));
  H5Tset_strpad(t, H5T_STR_NULLPAD);
  H5Tset_cset(t, H5T_CSET_UTF8);
  H5Handle s(H5Screate(H5S_SCALAR), H5Sclose);
  H5Handle a(H5Acreate2(obj, name, t, s, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  std::string padded = value;
  padded.resize(std::max<size_t>(1, value.size()), '\0');
  check_write(a.ok() ? H5Awrite(a, t, padded.data()) : -1, path, name);
}

void write_double_attr(hid_t obj, const char* name, const double* v, hsize_t n,
                       const std::string& path) {
  H5Handle s(H5Screate_simple(1, &n, nullptr), H5Sclose);
  H5Handle a(H5Acreate2(obj, name, H5T_IEEE_F64LE, s, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  check_write(a.ok() ? H5Awrite(a, H5T_NATIVE_DOUBLE, v) : -1, path, name);
}

void write_int_attr(hid_t obj, const char* name, int64_t v, const std::string& path) {
  H5Handle s(H5Screate(H5S_SCALAR), H5Sclose);
  H5Handle a(H5Acreate2(obj, name, H5T_STD_I64LE, s, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  check_write(a.ok() ? H5Awrite(a, H5T_NATIVE_INT64, &v) : -1, path, name);
}

void require_hard_link(hid_t f, const std::string& link, const std::string& path) {
  size_t from = 0;
  while (from <= link.size()) {  // every component: "splits", then "splits/train"
    const size_t slash = link.find('/', from);
    const std::string part = link.substr(0, slash);
    H5L_info_t info;
    if (H5Lget_info(f, part.c_str(), &info, H5P_DEFAULT) < 0)
      fail(path, fmt::format("'/{}' cannot be read", part));
    if (info.type != H5L_TYPE_HARD)
      fail(path,
           fmt::format(
               "'/{}' is {} link: octbench reads only objects stored in the dataset file itself "
               "(re-create the file with `octbench import` or `octbench simulate`)",
               part,
               info.type == H5L_TYPE_EXTERNAL ? "an external"
               : info.type == H5L_TYPE_SOFT   ? "a soft"
                                              : "a user-defined"));
    if (slash == std::string::npos) break;
    from = slash + 1;
  }
}

void require_number_type(hid_t ds, H5T_class_t cls, const std::string& name,
                         const std::string& path) {
  H5Handle t(H5Dget_type(ds), H5Tclose);
  const size_t size = t.ok() ? H5Tget_size(t) : 0;
  const bool ok = t.ok() && H5Tget_class(t) == cls &&
                  (size == 1 || size == 2 || size == 4 || size == 8) &&
                  (cls != H5T_FLOAT || size >= 4);
  if (!ok)
    fail(path, fmt::format("'/{}' must hold {} numbers of 1 to 8 bytes (the file's type: {} "
                           "bytes{}): the file is damaged",
                           name, cls == H5T_FLOAT ? "floating-point" : "integer", size,
                           t.ok() && H5Tget_class(t) != cls ? ", another kind of value" : ""));
}

Storage check_storage(hid_t ds, const std::string& name, const std::string& path) {
  Storage st;
  H5Handle dcpl(H5Dget_create_plist(ds), H5Pclose);
  if (!dcpl.ok())
    fail(path, fmt::format("'/{}': its creation properties cannot be read (corrupted file)", name));
  const int ext = H5Pget_external_count(dcpl);
  if (ext != 0)
    fail(path,
         fmt::format(
             "'/{}' keeps its data in {} external file{}: refused, octbench reads only data stored "
             "in the "
             "dataset file itself (re-create it with `octbench import` or `octbench simulate`)",
             name, ext < 0 ? "unknown" : std::to_string(ext), ext == 1 ? "" : "s"));
  st.layout = H5Pget_layout(dcpl);
  if (st.layout == H5D_VIRTUAL)
    fail(path, fmt::format("'/{}' is a virtual dataset (its data maps onto other files): refused, "
                           "octbench reads only "
                           "data stored in the dataset file itself",
                           name));
  if (st.layout == H5D_COMPACT)  // data inside the object header: libhdf5 1.10.8 overflows its
                                 // buffer on a damaged one
    fail(path, fmt::format("'/{}' uses the compact storage layout: refused (octbench writes "
                           "contiguous and chunked "
                           "datasets only; re-create the file)",
                           name));
  if (st.layout != H5D_CONTIGUOUS && st.layout != H5D_CHUNKED)
    fail(path, fmt::format("'/{}' has an unknown storage layout", name));
  const int nf = H5Pget_nfilters(dcpl);
  if (nf < 0 || nf > 8) fail(path, fmt::format("'/{}': its filter pipeline cannot be read", name));
  for (int i = 0; i < nf; ++i) {
    unsigned flags = 0, cd[8];
    size_t ncd = 8;
    char fname[64];
    unsigned config = 0;
    const H5Z_filter_t id = H5Pget_filter2(dcpl, static_cast<unsigned>(i), &flags, &ncd, cd,
                                           sizeof fname, fname, &config);
    if (id != H5Z_FILTER_DEFLATE && id != H5Z_FILTER_SHUFFLE && id != H5Z_FILTER_FLETCHER32)
      fail(path, fmt::format("'/{}' uses HDF5 filter {} : refused (octbench reads deflate, shuffle "
                             "and Fletcher-32 only)",
                             name, static_cast<int>(id)));
    st.filters.push_back(id);
  }
  if (st.layout == H5D_CHUNKED) {
    H5Handle space(H5Dget_space(ds), H5Sclose);
    const int rank = H5Sget_simple_extent_ndims(space);
    st.chunk.resize(static_cast<size_t>(std::max(rank, 0)));
    if (rank <= 0 || H5Pget_chunk(dcpl, rank, st.chunk.data()) != rank)
      fail(path, fmt::format("'/{}': its chunk shape cannot be read", name));
  }
  H5Handle space(H5Dget_space(ds), H5Sclose);
  const hssize_t points = H5Sget_simple_extent_npoints(space);
  if (points < 0) fail(path, fmt::format("'/{}': its shape cannot be read", name));
  if (points == 0) return st;
  if (st.layout == H5D_CHUNKED) {
    // every chunk allocated (H5Dget_space_status cannot tell for compressed data)
    std::vector<hsize_t> dims(st.chunk.size());
    H5Sget_simple_extent_dims(space, dims.data(), nullptr);
    hsize_t expected = 1, stored = 0;
    for (size_t i = 0; i < dims.size(); ++i) {
      if (st.chunk[i] == 0) fail(path, fmt::format("'/{}' has a zero chunk dimension", name));
      expected *= (dims[i] + st.chunk[i] - 1) / st.chunk[i];
    }
    if (H5Dget_num_chunks(ds, space, &stored) < 0)
      fail(path, fmt::format("'/{}': its chunk index cannot be read", name));
    if (stored != expected)
      fail(path, fmt::format("'/{}' stores {} of its {} chunks: the unwritten ones would read as "
                             "zeros (the file is "
                             "incomplete; re-create it)",
                             name, stored, expected));
  } else {
    H5D_space_status_t status;
    if (H5Dget_space_status(ds, &status) < 0)
      fail(path, fmt::format("'/{}': its storage cannot be read", name));
    if (status != H5D_SPACE_STATUS_ALLOCATED)
      fail(path, fmt::format("'/{}' was never written: it would read as zeros (the file is "
                             "incomplete; re-create it)",
                             name));
  }
  return st;
}

uint32_t fletcher32(const uint8_t* data, size_t n) {
  size_t len = n / 2;
  uint32_t sum1 = 0, sum2 = 0;
  while (len) {
    size_t t = len > 360 ? 360 : len;
    len -= t;
    do {
      sum1 += static_cast<uint32_t>((static_cast<uint16_t>(data[0]) << 8) |
                                    static_cast<uint16_t>(data[1]));
      data += 2;
      sum2 += sum1;
    } while (--t);
    sum1 = (sum1 & 0xffff) + (sum1 >> 16);
    sum2 = (sum2 & 0xffff) + (sum2 >> 16);
  }
  if (n % 2) {
    sum1 += static_cast<uint32_t>(static_cast<uint16_t>(*data) << 8);
    sum2 += sum1;
    sum1 = (sum1 & 0xffff) + (sum1 >> 16);
    sum2 = (sum2 & 0xffff) + (sum2 >> 16);
  }
  sum1 = (sum1 & 0xffff) + (sum1 >> 16);
  sum2 = (sum2 & 0xffff) + (sum2 >> 16);
  return (sum2 << 16) | sum1;
}

bool inflate_exact(const std::vector<uint8_t>& in, std::vector<uint8_t>& out, size_t want) {
  out.assign(want, 0);
  z_stream z{};
  if (inflateInit(&z) != Z_OK) return false;
  z.next_in = const_cast<Bytef*>(in.data());
  z.avail_in = static_cast<uInt>(in.size());
  z.next_out = out.data();
  z.avail_out = static_cast<uInt>(want);
  int rc = inflate(&z, Z_FINISH);
  const bool ok = rc == Z_STREAM_END && z.total_out == want;
  inflateEnd(&z);
  return ok;
}

}  // namespace octb::h5
