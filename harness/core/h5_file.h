// HDF5 for the dataset reader and writer (dataset.cpp, dataset_preflight.cpp,
// dataset_writer.cpp): the lock every call takes, handles, attributes, the
// storage checks and checksums. Private to the core.
#pragma once
#include <hdf5.h>

#include <array>
#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

namespace octb::h5 {

// The Debian HDF5 build is not thread-safe: serialise every call.
std::recursive_mutex& h5_mutex();

// In the preflight child (one thread, forked while the parent held the
// mutex) the mutex is never taken: its owner does not exist there.
extern bool in_preflight_child;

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

void quiet_hdf5();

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

[[noreturn]] void fail(const std::string& path, const std::string& what);

std::vector<hsize_t> dims_of(hid_t ds);

bool has_link(hid_t loc, const char* name);

std::string read_string_attr(hid_t obj, const char* name, const std::string& path,
                             bool required = true);

std::vector<double> read_double_attr(hid_t obj, const char* name, size_t n,
                                     const std::string& path);

void check_write(herr_t rc, const std::string& path, const char* what);

// Fixed-length (no global heap), NUL-padded, UTF-8.
void write_string_attr(hid_t obj, const char* name, const std::string& value,
                       const std::string& path);

void write_double_attr(hid_t obj, const char* name, const double* v, hsize_t n,
                       const std::string& path);

void write_int_attr(hid_t obj, const char* name, int64_t v, const std::string& path);

// Only hard links inside this file: an external link would make the reader
// open another file the user never named, a soft link another object.
void require_hard_link(hid_t f, const std::string& link, const std::string& path);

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
                         const std::string& path);

Storage check_storage(hid_t ds, const std::string& name, const std::string& path);

// HDF5's Fletcher-32 (H5_checksum_fletcher32), to check chunks read directly.
uint32_t fletcher32(const uint8_t* data, size_t n);

// Inflates `in` into exactly `want` bytes; more output than that is refused
// before it is allocated (a deflate bomb), less is a truncated chunk.
bool inflate_exact(const std::vector<uint8_t>& in, std::vector<uint8_t>& out, size_t want);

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

}  // namespace octb::h5
