#include "octbench/dataset.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <hdf5.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <numeric>
#include <random>
#include <set>

#include "octbench/atomic_file.h"
#include "octbench/error.h"
#include "octbench/preemption.h"
#include "octbench/provenance.h"
#include "octbench/utf8.h"
#include "run_counters.h"

namespace octb {

const std::vector<std::string>& known_markers() {
  static const std::vector<std::string> markers{"A", "B", "needle"};
  return markers;
}

namespace {

// The Debian HDF5 build is not thread-safe: serialise every call.
std::recursive_mutex& h5_mutex() {
  static std::recursive_mutex m;
  return m;
}

// In the preflight child (one thread, forked while the parent held the
// mutex) the mutex is never taken: its owner does not exist there.
bool in_preflight_child = false;

struct H5Lock {
  H5Lock() {
    if (!in_preflight_child) h5_mutex().lock();
  }
  ~H5Lock() {
    if (!in_preflight_child) h5_mutex().unlock();
  }
  H5Lock(const H5Lock&) = delete;
  H5Lock& operator=(const H5Lock&) = delete;
};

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

struct H5Handle {
  hid_t id = -1;
  herr_t (*close)(hid_t) = nullptr;
  H5Handle(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  ~H5Handle() {
    if (id >= 0 && close) close(id);
  }
  H5Handle(const H5Handle&) = delete;
  operator hid_t() const { return id; }
  bool ok() const { return id >= 0; }
};

bool is_known_marker(const std::string& m) {
  const auto& k = known_markers();
  return std::find(k.begin(), k.end(), m) != k.end();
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

std::string read_string_attr(hid_t obj, const char* name, const std::string& path,
                             bool required = true) {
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

// Fixed-length (no global heap), NUL-padded, UTF-8.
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

// Only hard links inside this file: an external link would make the reader
// open another file the user never named, a soft link another object.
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

// The storage of a dataset: in this file (no external raw files, no virtual
// mapping onto other files), with no filter but the ones the writer uses, and
// every chunk written (a chunk never written reads as zeros).
struct Storage {
  H5D_layout_t layout = H5D_CONTIGUOUS;
  std::vector<H5Z_filter_t> filters;  // in pipeline (write) order
  std::vector<hsize_t> chunk;
};

// A numeric dataset's type in the file: the class octbench reads it as, and a
// plain size. libhdf5 sizes its conversion buffer from the file's type (the
// h5 fuzzer found 4.3 GB allocations under H5Dread from a few-KB file).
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

// HDF5's Fletcher-32 (H5_checksum_fletcher32), to check chunks read directly.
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

// Inflates `in` into exactly `want` bytes; more output than that is refused
// before it is allocated (a deflate bomb), less is a truncated chunk.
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

// The file and memory dataspaces of volume `index` in /volumes.
struct VolumeSlab {
  H5Handle file, memory;
  VolumeSlab(hid_t volumes, int64_t index, const std::array<int64_t, 3>& shape)
      : file(H5Dget_space(volumes), H5Sclose), memory(-1, H5Sclose) {
    const hsize_t start[4] = {static_cast<hsize_t>(index), 0, 0, 0};
    const hsize_t count[4] = {1, static_cast<hsize_t>(shape[0]), static_cast<hsize_t>(shape[1]),
                              static_cast<hsize_t>(shape[2])};
    H5Sselect_hyperslab(file, H5S_SELECT_SET, start, nullptr, count, nullptr);
    memory.id = H5Screate_simple(4, count, nullptr);
  }
};

}  // namespace

// ---- reader ------------------------------------------------------------------

namespace {
// (see Dataset::preflight_in_child)
// libhdf5 parses a file's superblock, object headers and heaps before octbench
// can check anything, and on malformed files it can crash there (the h5
// fuzzer found a heap-use-after-free under H5Aexists). So a file is first
// opened and checked in a forked child: when the child dies of a signal or
// hangs, the file is refused and this process never hands it to the library.
// (Crash isolation, not memory safety: damage that does not crash the child
// is not seen.)
}  // namespace

namespace {
// libhdf5 sizes some of its buffers from fields of the file (the h5 fuzzer
// found a 4.3 GB allocation under H5Dread, made from a file of a few KB). The
// child may grow its address space by this much; past it an allocation fails
// there, the child reports an error, and the file is refused. (Not under
// AddressSanitizer, which reserves terabytes of address space up front; the
// fuzzers cap allocations themselves.)
constexpr uint64_t kPreflightGrowthBytes = uint64_t{2} << 30;

#if defined(__SANITIZE_ADDRESS__)
#define OCTB_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define OCTB_ASAN 1
#endif
#endif

void limit_address_space_growth(uint64_t bytes) {
#ifndef OCTB_ASAN
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return;
  unsigned long long pages = 0;
  const int got = std::fscanf(f, "%llu", &pages);
  std::fclose(f);
  if (got != 1) return;
  const uint64_t now = pages * static_cast<uint64_t>(::sysconf(_SC_PAGESIZE));
  struct rlimit rl;
  rl.rlim_cur = rl.rlim_max = now + bytes;
  ::setrlimit(RLIMIT_AS, &rl);
#else
  (void)bytes;
#endif
}
}  // namespace

void Dataset::preflight_in_child(const std::string& path) {
  std::fflush(nullptr);
  int msg[2];
  if (::pipe(msg) != 0) return;  // no pipe to spare: check in this process, as before
  const pid_t pid = ::fork();
  if (pid < 0) {  // no process to spare: check in this one, as before
    ::close(msg[0]);
    ::close(msg[1]);
    return;
  }
  if (pid == 0) {
    ::close(msg[0]);
    in_preflight_child = true;
    // a crash must end the child by its signal, whatever handlers the process
    // installed (a fuzzer's or a sanitizer's would turn it into an exit code)
    for (int sig : {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT, SIGALRM}) ::signal(sig, SIG_DFL);
    reset_preemption_signals_in_child();  // no watcher thread here: SIGTERM ends the child
    ::alarm(60);
    limit_address_space_growth(kPreflightGrowthBytes);
    // fault injection for the tests: the library crashing on this file
    const char* f = std::getenv("OCTBENCH_FAULT_INJECT");
    if (!f) f = std::getenv("OCTB_FAULT_INJECT");  // the older name, still read
    if (f && std::string(f) == "hdf5-crash") ::raise(SIGSEGV);
    int rc = 0;
    try {
      Dataset::open_impl(path);
    } catch (const InputError& e) {
      // the parent refuses the file with this message, without opening it itself
      const std::string m = e.what();
      for (size_t off = 0; off < m.size();) {
        const ssize_t w = ::write(msg[1], m.data() + off, m.size() - off);
        if (w <= 0) break;
        off += static_cast<size_t>(w);
      }
      rc = 3;
    } catch (...) {
      rc = 4;
    }
    ::_exit(rc);
  }
  ::close(msg[1]);
  std::string refusal;
  char buf[4096];
  for (;;) {
    const ssize_t r = ::read(msg[0], buf, sizeof buf);
    if (r > 0) {
      if (refusal.size() < (1u << 16)) refusal.append(buf, static_cast<size_t>(r));
    } else if (r == 0 || errno != EINTR) {
      break;
    }
  }
  ::close(msg[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 3 && !refusal.empty()) throw InputError(refusal);
  const bool crashed =
      WIFSIGNALED(status) || (WIFEXITED(status) && WEXITSTATUS(status) != 0 &&
                              WEXITSTATUS(status) != 3 && WEXITSTATUS(status) != 4);
  if (crashed && !WIFSIGNALED(status))
    fail(path, fmt::format("the file crashed the HDF5 library while its structure was checked "
                           "(exit status {}, in a "
                           "separate process): it is malformed; refused",
                           WEXITSTATUS(status)));
  if (crashed)
    fail(path, fmt::format(
                   "the file crashed the HDF5 library while its structure was checked ({}{}): it "
                   "is malformed; "
                   "refused (re-create it with `octbench import` or `octbench simulate`)",
                   WTERMSIG(status) == SIGALRM ? "no answer in 60 s" : strsignal(WTERMSIG(status)),
                   WTERMSIG(status) == SIGALRM ? "" : ", in a separate process"));
}

std::shared_ptr<Dataset> Dataset::open(const std::string& path) {
  ++detail::datasets_opened;
  {
    // no other thread is inside HDF5 while the child is forked
    H5Lock lock;
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) fail(path, "no such file");
    if (!std::filesystem::is_regular_file(path, ec)) fail(path, "not a regular file");
    preflight_in_child(path);
    return open_impl(path);
  }
}

std::shared_ptr<Dataset> Dataset::open_impl(const std::string& path) {
  quiet_hdf5();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) fail(path, "no such file");
  if (!std::filesystem::is_regular_file(path, ec)) fail(path, "not a regular file");
  const auto file_bytes = std::filesystem::file_size(path, ec);
  if (H5Fis_hdf5(path.c_str()) <= 0)
    fail(path, "not an HDF5 file (or its header is truncated or corrupted)");
  std::shared_ptr<Dataset> d(new Dataset());
  d->path_ = path;
  d->file_ = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (d->file_ < 0) fail(path, "cannot be opened as HDF5 (truncated or corrupted?)");
  const hid_t f = d->file_;
  H5Handle root(H5Gopen2(f, "/", H5P_DEFAULT), H5Gclose);
  if (!root.ok()) fail(path, "root group cannot be read (corrupted file)");

  // schema
  if (H5Aexists(root, "schema_version") <= 0)
    fail(path,
         "attribute 'schema_version' is missing: not an octbench dataset (make one with `octbench "
         "simulate` or `octbench import`)");
  int64_t schema = 0;
  {
    H5Handle a(H5Aopen(root, "schema_version", H5P_DEFAULT), H5Aclose);
    if (H5Aread(a, H5T_NATIVE_INT64, &schema) < 0)
      fail(path, "attribute 'schema_version' cannot be read");
  }
  if (schema != kDatasetSchemaVersion)
    fail(path, fmt::format("schema version {} is not supported (this octbench reads version {}: "
                           "re-create the file with "
                           "`octbench simulate` or `octbench import`)",
                           schema, kDatasetSchemaVersion));

  // volumes
  if (!has_link(f, "volumes")) fail(path, "dataset '/volumes' is missing");
  d->volumes_ = H5Dopen2(f, "volumes", H5P_DEFAULT);
  if (d->volumes_ < 0) fail(path, "'/volumes' cannot be opened (corrupted file)");
  {
    H5Handle t(H5Dget_type(d->volumes_), H5Tclose);
    if (H5Tget_class(t) != H5T_INTEGER || H5Tget_size(t) != 1 || H5Tget_sign(t) != H5T_SGN_NONE)
      fail(path, "'/volumes' must be uint8");
  }
  require_hard_link(f, "volumes", path);
  auto vd = dims_of(d->volumes_);
  if (vd.size() != 4)
    fail(path, fmt::format("'/volumes' must have rank 4 [N, Z, Y, X], has rank {}", vd.size()));
  for (int i = 0; i < 4; ++i)
    if (vd[i] == 0 || vd[i] > (i == 0 ? (1u << 24) : 4096u))
      fail(path, fmt::format("'/volumes' has an implausible dimension {} = {}", i, vd[i]));
  const double bytes = static_cast<double>(vd[1]) * vd[2] * vd[3];
  if (bytes > static_cast<double>(kMaxVolumeBytes))
    fail(path, fmt::format("'/volumes' declares volumes of {} x {} x {} = {:.2f} GiB each, over "
                           "the {} MiB a single volume "
                           "may take (resample it smaller with `octbench import --size`)",
                           vd[1], vd[2], vd[3], bytes / (1 << 30), kMaxVolumeBytes >> 20));
  if (bytes * vd[0] > static_cast<double>(kMaxDatasetBytes))
    fail(path, fmt::format("'/volumes' claims {:.1f} GiB, over the {} GiB limit",
                           bytes * vd[0] / (1 << 30), kMaxDatasetBytes >> 30));
  {
    const Storage st = check_storage(d->volumes_, "volumes", path);
    if (st.layout == H5D_CHUNKED) {
      if (st.chunk.size() != 4 || st.chunk[0] != 1 || st.chunk[1] != vd[1] ||
          st.chunk[2] != vd[2] || st.chunk[3] != vd[3])
        fail(path,
             "'/volumes' must be stored one volume per chunk [1, Z, Y, X] (re-create it with "
             "`octbench import`)");
      H5Handle space(H5Dget_space(d->volumes_), H5Sclose);
      hsize_t nchunks = 0;
      if (H5Dget_num_chunks(d->volumes_, space, &nchunks) < 0 || nchunks != vd[0])
        fail(path, fmt::format("'/volumes' declares {} volumes but stores {}: the missing ones "
                               "would read as zeros (the "
                               "file is incomplete; re-create it)",
                               vd[0], nchunks));
      d->filters_.assign(st.filters.begin(), st.filters.end());
      d->direct_chunks_ = true;
    } else if (!st.filters.empty()) {
      fail(path, "'/volumes' has filters without chunks");
    } else {
      // contiguous: read by octbench from the offset libhdf5 reports, bounded by the
      // file's size (libhdf5 1.10.8 overflowed a heap buffer reading a damaged one)
      const haddr_t off = H5Dget_offset(d->volumes_);
      const double need = bytes * static_cast<double>(vd[0]);
      if (off == HADDR_UNDEF || ec ||
          static_cast<double>(off) + need > static_cast<double>(file_bytes))
        fail(path, fmt::format("'/volumes' is stored contiguously at offset {} with {:.0f} bytes, "
                               "beyond the file's {} "
                               "bytes (truncated or corrupted)",
                               off == HADDR_UNDEF ? std::string("none") : std::to_string(off), need,
                               file_bytes));
    }
    const hsize_t stored = H5Dget_storage_size(d->volumes_);
    if (!ec && stored > file_bytes)
      fail(path,
           fmt::format(
               "'/volumes' claims {} stored bytes in a file of {} bytes (truncated or corrupted)",
               stored, file_bytes));
  }
  d->n_ = static_cast<int64_t>(vd[0]);
  d->meta_.shape = {static_cast<int64_t>(vd[1]), static_cast<int64_t>(vd[2]),
                    static_cast<int64_t>(vd[3])};

  // poses
  if (!has_link(f, "poses")) fail(path, "dataset '/poses' is missing");
  {
    require_hard_link(f, "poses", path);
    H5Handle p(H5Dopen2(f, "poses", H5P_DEFAULT), H5Dclose);
    if (!p.ok()) fail(path, "'/poses' cannot be opened");
    check_storage(p, "poses", path);
    require_number_type(p, H5T_FLOAT, "poses", path);
    auto pd = dims_of(p);
    if (pd.size() != 2 || pd[1] != 6)
      fail(path, "'/poses' must be [N, 6] (t_x, t_y, t_z, θ_x, θ_y, θ_z)");
    if (static_cast<int64_t>(pd[0]) != d->n_)
      fail(path, fmt::format("'/poses' has {} rows but '/volumes' has {} volumes", pd[0], d->n_));
    Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor> rows(d->n_, 6);
    if (H5Dread(p, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows.data()) < 0)
      fail(path, "'/poses' cannot be read (corrupted file)");
    for (int64_t i = 0; i < d->n_; ++i)
      for (int k = 0; k < 6; ++k)
        if (!std::isfinite(rows(i, k)))
          fail(path, fmt::format("'/poses' row {} column {} is not finite", i, k));
    d->poses_ = rows;
  }

  // splits
  std::set<int64_t> seen;
  for (const char* name : {"train", "val", "test"}) {
    std::string link = std::string("splits/") + name;
    auto& v = d->splits_[name];
    if (!has_link(f, "splits") || !has_link(f, link.c_str())) continue;
    require_hard_link(f, link, path);
    H5Handle s(H5Dopen2(f, link.c_str(), H5P_DEFAULT), H5Dclose);
    if (!s.ok()) fail(path, fmt::format("'/{}' cannot be opened", link));
    check_storage(s, link, path);
    require_number_type(s, H5T_INTEGER, link, path);
    auto sd = dims_of(s);
    if (sd.size() != 1 || static_cast<int64_t>(sd[0]) > d->n_)
      fail(path, fmt::format("'/{}' must be a 1-D index list of at most N entries", link));
    v.resize(sd[0]);
    if (sd[0] && H5Dread(s, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0)
      fail(path, fmt::format("'/{}' cannot be read", link));
    for (auto i : v) {
      if (i < 0 || i >= d->n_)
        fail(path, fmt::format("'/{}' holds index {} outside [0, {})", link, i, d->n_));
      if (!seen.insert(i).second)
        fail(path, fmt::format("'/{}': index {} is also in another split (splits must be disjoint)",
                               link, i));
    }
  }

  // per-volume CRC-32 (schema 2): catches changes Fletcher-32 misses
  {
    if (!has_link(f, "volume_crc32"))
      fail(path,
           "dataset '/volume_crc32' is missing (schema version 2 keeps a CRC-32 of every volume; "
           "the file is damaged)");
    require_hard_link(f, "volume_crc32", path);
    H5Handle c(H5Dopen2(f, "volume_crc32", H5P_DEFAULT), H5Dclose);
    if (!c.ok()) fail(path, "'/volume_crc32' cannot be opened");
    check_storage(c, "volume_crc32", path);
    require_number_type(c, H5T_INTEGER, "volume_crc32", path);
    auto cd = dims_of(c);
    if (cd.size() != 1 || static_cast<int64_t>(cd[0]) != d->n_)
      fail(path, fmt::format("'/volume_crc32' must hold one value per volume ({})", d->n_));
    d->crc_.resize(static_cast<size_t>(d->n_));
    if (H5Dread(c, H5T_NATIVE_UINT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, d->crc_.data()) < 0)
      fail(path, "'/volume_crc32' cannot be read (corrupted file)");
  }

  // attributes
  auto sp = read_double_attr(root, "spacing_mm", 3, path);
  auto fov = read_double_attr(root, "fov_mm", 3, path);
  for (int i = 0; i < 3; ++i) {
    if (!(sp[i] > 0) || !std::isfinite(sp[i]))
      fail(path, "attribute 'spacing_mm' must be positive");
    if (!std::isfinite(fov[i])) fail(path, "attribute 'fov_mm' must be finite");
    d->meta_.spacing_mm[i] = sp[i];
    d->meta_.fov_mm[i] = fov[i];
  }
  d->meta_.marker = read_string_attr(root, "marker", path);
  if (!is_known_marker(d->meta_.marker))
    fail(path, fmt::format("attribute 'marker' is '{}', not a marker octbench knows ({}): write "
                           "one of these (`octbench simulate --marker`, `octbench import` writes "
                           "needle)",
                           d->meta_.marker.substr(0, 64), fmt::join(known_markers(), ", ")));
  std::string src = read_string_attr(root, "source", path);
  d->meta_.source = nlohmann::json::parse(src, nullptr, false);
  if (d->meta_.source.is_discarded()) fail(path, "attribute 'source' is not valid JSON");
  d->meta_.created = read_string_attr(root, "created", path, false);
  d->meta_.octbench_version = read_string_attr(root, "octbench_version", path, false);

  // objects (occlusion)
  if (has_link(f, "objects")) {
    require_hard_link(f, "objects", path);
    H5Handle o(H5Dopen2(f, "objects", H5P_DEFAULT), H5Dclose);
    if (!o.ok()) fail(path, "'/objects' cannot be opened");
    check_storage(o, "objects", path);
    auto od = dims_of(o);
    if (od.size() != 2 || static_cast<int64_t>(od[0]) != d->n_ || od[1] > 256)
      fail(path, "'/objects' must be uint8 [N, K]");
    std::string names = read_string_attr(o, "names", path);
    auto j = nlohmann::json::parse(names, nullptr, false);
    if (!j.is_array() || j.size() != od[1])
      fail(path, "'/objects' attribute 'names' must list K names (JSON)");
    for (const auto& x : j) {
      if (!x.is_string())
        fail(path, "'/objects' attribute 'names' must list K names (JSON strings)");
      d->meta_.object_names.push_back(x.get<std::string>());
    }
    Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> m(d->n_, od[1]);
    if (od[1] && H5Dread(o, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, m.data()) < 0)
      fail(path, "'/objects' cannot be read");
    d->objects_ = m;
  }
  // source file names (imported sets)
  if (has_link(f, "source_files")) {
    require_hard_link(f, "source_files", path);
    H5Handle sf(H5Dopen2(f, "source_files", H5P_DEFAULT), H5Dclose);
    if (!sf.ok()) fail(path, "'/source_files' cannot be opened");
    check_storage(sf, "source_files", path);
    H5Handle t(H5Dget_type(sf), H5Tclose);
    if (H5Tget_class(t) != H5T_STRING || H5Tis_variable_str(t) != 0)
      fail(path, "'/source_files' must hold fixed-length strings");
    const size_t len = H5Tget_size(t);
    auto sd = dims_of(sf);
    if (sd.size() != 1 || static_cast<int64_t>(sd[0]) != d->n_)
      fail(path, fmt::format("'/source_files' must hold one name per volume ({})", d->n_));
    if (len == 0 || len > kMaxSourceFileName)
      fail(path, fmt::format("'/source_files' names of {} bytes: must be 1 to {}", len,
                             kMaxSourceFileName));
    std::vector<char> buf(len * static_cast<size_t>(d->n_));
    H5Handle mt(H5Tcopy(t), H5Tclose);  // the stored type: no charset conversion
    if (H5Dread(sf, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) < 0)
      fail(path, "'/source_files' cannot be read (corrupted file)");
    d->source_files_.reserve(static_cast<size_t>(d->n_));
    for (int64_t i = 0; i < d->n_; ++i) {
      const char* b = buf.data() + static_cast<size_t>(i) * len;
      std::string name(b, strnlen(b, len));
      if (name.empty() || !is_valid_utf8(name))
        fail(path, fmt::format("'/source_files' entry {} is empty or not valid UTF-8", i));
      d->source_files_.push_back(std::move(name));
    }
  }
  return d;
}

Dataset::~Dataset() {
  H5Lock lock;
  if (volumes_ >= 0) H5Dclose(volumes_);
  if (file_ >= 0) H5Fclose(file_);
}

const std::vector<int64_t>& Dataset::split(const std::string& name) const {
  static const std::vector<int64_t> empty;
  auto it = splits_.find(name);
  if (name != "train" && name != "val" && name != "test")
    throw InputError(fmt::format("unknown split '{}' (splits: train, val, test)", name));
  return it == splits_.end() ? empty : it->second;
}

torch::Tensor Dataset::volume(int64_t index) const {
  if (index < 0 || index >= n_)
    throw InputError(
        fmt::format("dataset '{}': volume index {} outside [0, {})", path_, index, n_));
  auto out = torch::empty({meta_.shape[0], meta_.shape[1], meta_.shape[2]}, torch::kUInt8);
  uint8_t* dst = out.data_ptr<uint8_t>();
  const size_t raw = static_cast<size_t>(meta_.shape[0] * meta_.shape[1] * meta_.shape[2]);
  H5Lock lock;
  if (direct_chunks_) {
    // The chunk is read as stored and decoded here, so that its inflated size
    // is bounded by the volume's (HDF5's own deflate filter grows its buffer
    // without limit) and both checksums are checked.
    const hsize_t offset[4] = {static_cast<hsize_t>(index), 0, 0, 0};
    hsize_t stored = 0;
    if (H5Dget_chunk_storage_size(volumes_, offset, &stored) < 0 || stored == 0)
      fail(path_, fmt::format("volume {} is not stored (the file is incomplete)", index));
    if (stored > raw + raw / 8 + 4096)
      fail(path_,
           fmt::format("volume {} claims {} stored bytes for a {}-byte volume (corrupted file)",
                       index, stored, raw));
    std::vector<uint8_t> buf(static_cast<size_t>(stored)), next;
    uint32_t mask = 0;
    if (H5Dread_chunk(volumes_, H5P_DEFAULT, offset, &mask, buf.data()) < 0)
      fail(path_, fmt::format("volume {} cannot be read: its chunk is truncated", index));
    size_t expect = raw;  // the size after each filter, on the way back
    std::vector<size_t> size_at(filters_.size() + 1, raw);
    for (size_t i = 0; i < filters_.size(); ++i) {
      const bool applied = !(mask & (1u << i));
      size_at[i + 1] = size_at[i] + (applied && filters_[i] == H5Z_FILTER_FLETCHER32 ? 4 : 0);
    }
    for (size_t i = filters_.size(); i-- > 0;) {
      if (mask & (1u << i)) continue;  // the writer skipped this filter for this chunk
      expect = size_at[i];
      if (filters_[i] == H5Z_FILTER_DEFLATE) {
        if (!inflate_exact(buf, next, size_at[i + 1]))
          fail(path_, fmt::format("volume {} cannot be read: its compressed data is corrupted or "
                                  "larger than the volume",
                                  index));
        buf.swap(next);
      } else if (filters_[i] == H5Z_FILTER_FLETCHER32) {
        if (buf.size() != expect + 4)
          fail(path_, fmt::format("volume {} has a truncated chunk", index));
        const uint32_t sum = fletcher32(buf.data(), expect);
        const uint8_t* t = buf.data() + expect;
        const uint32_t stored_sum =
            uint32_t(t[0]) | uint32_t(t[1]) << 8 | uint32_t(t[2]) << 16 | uint32_t(t[3]) << 24;
        const uint32_t reversed =
            ((sum & 0x00ff00ffu) << 8) | ((sum >> 8) & 0x00ff00ffu);  // HDF5 < 1.6.3 byte order
        if (stored_sum != sum && stored_sum != reversed)
          fail(path_, fmt::format("volume {} fails its Fletcher-32 checksum (the file is damaged)",
                                  index));
        buf.resize(expect);
      }  // shuffle of 1-byte elements is the identity
    }
    if (buf.size() != raw)
      fail(path_, fmt::format("volume {} decodes to {} bytes, not {}", index, buf.size(), raw));
    std::memcpy(dst, buf.data(), raw);
  } else {
    // contiguous (checked against the file's size at open): read here with pread
    const haddr_t base = H5Dget_offset(volumes_);
    if (base == HADDR_UNDEF) fail(path_, fmt::format("volume {} has no storage", index));
    const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) fail(path_, fmt::format("cannot be read again ({})", std::strerror(errno)));
    size_t got = 0;
    const off_t at = static_cast<off_t>(base + static_cast<haddr_t>(index) * raw);
    while (got < raw) {
      const ssize_t r = ::pread(fd, dst + got, raw - got, at + static_cast<off_t>(got));
      if (r <= 0) break;
      got += static_cast<size_t>(r);
    }
    ::close(fd);
    if (got != raw) fail(path_, fmt::format("volume {} is truncated", index));
  }
  if (!crc_.empty()) {
    const uint32_t c =
        static_cast<uint32_t>(crc32(crc32(0L, Z_NULL, 0), dst, static_cast<uInt>(raw)));
    if (c != crc_[static_cast<size_t>(index)])
      fail(path_, fmt::format("volume {} fails its CRC-32 (stored {:08x}, read {:08x}): the file "
                              "is damaged; re-create or "
                              "re-download it",
                              index, crc_[static_cast<size_t>(index)], c));
  }
  return out;
}

// ---- writer ------------------------------------------------------------------

DatasetWriter::DatasetWriter(std::string path, int64_t count, const DatasetMeta& meta)
    : path_(std::move(path)),
      n_(count),
      meta_(meta),
      written_(static_cast<size_t>(count), false),
      crc_(static_cast<size_t>(std::max<int64_t>(count, 0)), 0) {
  if (count <= 0) throw InputError(fmt::format("dataset '{}': count must be positive", path_));
  if (!is_known_marker(meta.marker))
    throw InputError(fmt::format("dataset '{}': marker '{}' is not one octbench knows ({})", path_,
                                 meta.marker, fmt::join(known_markers(), ", ")));
  for (auto s : meta.shape)
    if (s <= 0) throw InputError(fmt::format("dataset '{}': volume shape must be positive", path_));
  H5Lock lock;
  quiet_hdf5();
  auto parent = std::filesystem::path(path_).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  out_ = std::make_unique<AtomicFile>(path_);
  tmp_ = out_->tmp_path();
  file_ = H5Fcreate(tmp_.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (file_ < 0) throw InputError(fmt::format("dataset '{}': cannot create '{}'", path_, tmp_));
  hsize_t dims[4] = {static_cast<hsize_t>(count), static_cast<hsize_t>(meta.shape[0]),
                     static_cast<hsize_t>(meta.shape[1]), static_cast<hsize_t>(meta.shape[2])};
  hsize_t chunk[4] = {1, dims[1], dims[2], dims[3]};
  H5Handle space(H5Screate_simple(4, dims, nullptr), H5Sclose);
  H5Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  H5Pset_chunk(dcpl, 4, chunk);
  H5Pset_fletcher32(dcpl);
  H5Pset_shuffle(dcpl);
  H5Pset_deflate(dcpl, 4);
  volumes_ = H5Dcreate2(file_, "volumes", H5T_STD_U8LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  if (volumes_ < 0) throw InputError(fmt::format("dataset '{}': cannot create '/volumes'", path_));
  H5Handle root(H5Gopen2(file_, "/", H5P_DEFAULT), H5Gclose);
  write_int_attr(root, "schema_version", kDatasetSchemaVersion, path_);
  write_double_attr(root, "spacing_mm", meta.spacing_mm.data(), 3, path_);
  write_double_attr(root, "fov_mm", meta.fov_mm.data(), 3, path_);
  write_string_attr(root, "marker", meta.marker, path_);
  write_string_attr(root, "source", meta.source.dump(), path_);
  write_string_attr(root, "created", meta.created.empty() ? iso_time_now() : meta.created, path_);
  write_string_attr(root, "octbench_version", octbench_version(), path_);
  H5Handle g(H5Gcreate2(file_, "splits", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
}

bool DatasetWriter::close() {
  bool ok = true;
  if (volumes_ >= 0) {
    ok &= H5Dclose(volumes_) >= 0;
    volumes_ = -1;
  }
  if (file_ >= 0) {
    ok &= H5Fclose(file_) >= 0;
    file_ = -1;
  }
  return ok;
}

DatasetWriter::~DatasetWriter() {
  H5Lock lock;
  close();
  out_.reset();  // removes the partial file unless committed
}

void DatasetWriter::write_volume(int64_t index, const uint8_t* data) {
  if (index < 0 || index >= n_)
    throw Error(fmt::format("dataset writer: index {} out of range", index));
  // A suite's datasets are written before its first cell trains: stop here too,
  // or a preempted job would go on simulating until the job system kills it.
  if (preemption_requested())
    throw Preempted(fmt::format(
        "stopped by signal {} while writing dataset '{}' ({} of {} volumes written); the partial "
        "file is removed and --resume writes it again",
        preemption_signal(), path_, std::count(written_.begin(), written_.end(), true), n_));
  H5Lock lock;
  VolumeSlab slab(volumes_, index, meta_.shape);
  if (H5Dwrite(volumes_, H5T_NATIVE_UINT8, slab.memory, slab.file, H5P_DEFAULT, data) < 0)
    throw Error(fmt::format("dataset '{}': writing volume {} failed (disk full?)", path_, index));
  written_[static_cast<size_t>(index)] = true;
  const uInt raw = static_cast<uInt>(meta_.shape[0] * meta_.shape[1] * meta_.shape[2]);
  crc_[static_cast<size_t>(index)] = static_cast<uint32_t>(crc32(crc32(0L, Z_NULL, 0), data, raw));
}

void DatasetWriter::set_poses(const Eigen::MatrixXd& poses) {
  if (poses.rows() != n_ || poses.cols() != 6) throw Error("dataset writer: poses must be [N, 6]");
  Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor> rows = poses;
  H5Lock lock;
  hsize_t dims[2] = {static_cast<hsize_t>(n_), 6};
  H5Handle s(H5Screate_simple(2, dims, nullptr), H5Sclose);
  H5Handle d(H5Dcreate2(file_, "poses", H5T_IEEE_F64LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
             H5Dclose);
  check_write(
      d.ok() ? H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, rows.data()) : -1,
      path_, "'/poses'");
}

void DatasetWriter::set_split(const std::string& name, const std::vector<int64_t>& idx) {
  H5Lock lock;
  hsize_t dims[1] = {idx.size()};
  H5Handle s(H5Screate_simple(1, dims, nullptr), H5Sclose);
  std::string link = "splits/" + name;
  H5Handle d(
      H5Dcreate2(file_, link.c_str(), H5T_STD_I64LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
      H5Dclose);
  if (!d.ok()) check_write(-1, path_, "a split");
  if (!idx.empty())
    check_write(H5Dwrite(d, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, idx.data()), path_,
                "a split");
}

void DatasetWriter::set_objects(
    const Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic>& present) {
  Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> m = present;
  H5Lock lock;
  hsize_t dims[2] = {static_cast<hsize_t>(m.rows()), static_cast<hsize_t>(m.cols())};
  H5Handle s(H5Screate_simple(2, dims, nullptr), H5Sclose);
  H5Handle d(H5Dcreate2(file_, "objects", H5T_STD_U8LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
             H5Dclose);
  if (!d.ok()) check_write(-1, path_, "'/objects'");
  if (m.size())
    check_write(H5Dwrite(d, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, m.data()), path_,
                "'/objects'");
  write_string_attr(d, "names", nlohmann::json(meta_.object_names).dump(), path_);
}

void DatasetWriter::set_source_files(const std::vector<std::string>& names) {
  if (static_cast<int64_t>(names.size()) != n_)
    throw Error("dataset writer: source files must name every volume");
  size_t len = 1;
  for (const auto& n : names) {
    if (n.empty() || n.size() > kMaxSourceFileName || n.find('\0') != std::string::npos ||
        !is_valid_utf8(n))
      throw InputError(
          fmt::format("dataset '{}': source file name '{}' must be 1 to {} bytes of UTF-8", path_,
                      n, kMaxSourceFileName));
    len = std::max(len, n.size());
  }
  std::vector<char> buf(len * names.size(), '\0');
  for (size_t i = 0; i < names.size(); ++i)
    std::copy(names[i].begin(), names[i].end(), &buf[i * len]);
  H5Lock lock;
  H5Handle t(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(t, len);
  H5Tset_strpad(t, H5T_STR_NULLPAD);
  H5Tset_cset(t, H5T_CSET_UTF8);
  hsize_t dims[1] = {names.size()};
  H5Handle s(H5Screate_simple(1, dims, nullptr), H5Sclose);
  H5Handle d(H5Dcreate2(file_, "source_files", t, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
             H5Dclose);
  check_write(d.ok() ? H5Dwrite(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data()) : -1, path_,
              "'/source_files'");
}

void DatasetWriter::commit() {
  for (size_t i = 0; i < written_.size(); ++i)
    if (!written_[i])
      throw Error(fmt::format("dataset '{}': volume {} was never written", path_, i));
  H5Lock lock;
  {
    hsize_t dims[1] = {static_cast<hsize_t>(n_)};
    H5Handle s(H5Screate_simple(1, dims, nullptr), H5Sclose);
    H5Handle d(
        H5Dcreate2(file_, "volume_crc32", H5T_STD_U32LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
        H5Dclose);
    check_write(
        d.ok() ? H5Dwrite(d, H5T_NATIVE_UINT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, crc_.data()) : -1,
        path_, "'/volume_crc32'");
  }
  if (H5Fflush(file_, H5F_SCOPE_GLOBAL) < 0)
    throw Error(fmt::format("dataset '{}': writing failed (disk full?)", path_));
  if (!close())
    throw Error(fmt::format("dataset '{}': writing failed at close (disk full?)", path_));
  out_->commit();
  committed_ = true;
}

std::map<std::string, std::vector<int64_t>> random_split(int64_t n, std::array<double, 3> fr,
                                                         uint64_t seed) {
  double sum = fr[0] + fr[1] + fr[2];
  if (!(std::abs(sum - 1.0) < 1e-6) || fr[0] < 0 || fr[1] < 0 || fr[2] < 0)
    throw InputError(fmt::format("split fractions {},{},{} must be non-negative and sum to 1",
                                 fr[0], fr[1], fr[2]));
  std::vector<int64_t> idx(static_cast<size_t>(n));
  std::iota(idx.begin(), idx.end(), 0);
  std::mt19937_64 rng(seed);
  std::shuffle(idx.begin(), idx.end(), rng);
  const int64_t ntrain = std::llround(fr[0] * n), nval = std::llround(fr[1] * n);
  std::map<std::string, std::vector<int64_t>> out;
  out["train"].assign(idx.begin(), idx.begin() + ntrain);
  out["val"].assign(idx.begin() + ntrain, idx.begin() + std::min(n, ntrain + nval));
  out["test"].assign(idx.begin() + std::min(n, ntrain + nval), idx.end());
  for (auto& kv : out) std::sort(kv.second.begin(), kv.second.end());
  return out;
}

}  // namespace octb
