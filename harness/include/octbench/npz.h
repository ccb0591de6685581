// Strict reader for NumPy .npz archives (zip of .npy files), via libzip.
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace octb {

struct NpyArray {
  std::string descr;            // e.g. "|u1", "<f8"
  std::vector<int64_t> shape;
  bool fortran_order = false;   // column-major (the needle data set is stored so)
  std::vector<uint8_t> bytes;   // in the file's order
  int64_t count() const;
};

/// Parses one .npy buffer; throws InputError("<what>: ...") on anything malformed
/// (bad magic, unsupported version, header syntax, size mismatch).
NpyArray parse_npy(const std::vector<uint8_t>& buf, const std::string& what);

/// Reads the named arrays ("data" reads "data.npy") from an .npz file.
std::map<std::string, NpyArray> read_npz(const std::string& path, const std::vector<std::string>& names);

}  // namespace octb
