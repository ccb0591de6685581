// Strict reader for NumPy .npz archives (zip of .npy files), via libzip.
//
// Contract (docs/security.md): an archive is read member by member; each
// member's .npy header is parsed first (a hand-written parser, no regex,
// header at most kMaxNpyHeaderBytes), the array's byte count follows from the
// header's shape and dtype and must equal the member's stored size and be at
// most kMaxNpyArrayBytes, so nothing is inflated beyond what the header
// declares; each member's CRC-32 is checked against the archive's.
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace octb {

constexpr size_t kMaxNpyHeaderBytes = 64 * 1024;
constexpr int64_t kMaxNpyArrayBytes = int64_t{512} << 20;

struct NpyArray {
  std::string descr;  // e.g. "|u1", "<f8"
  std::vector<int64_t> shape;
  bool fortran_order = false;  // column-major (the needle data set is stored so)
  std::vector<uint8_t> bytes;  // in the file's order
  int64_t count() const;
};

/// The parsed header of a .npy buffer: fills descr, shape, fortran_order and
/// returns the offset of the data. Throws InputError("<what>: ...") on
/// anything malformed; `avail` may be only the start of the buffer.
size_t parse_npy_header(const uint8_t* data, size_t avail, NpyArray& out, const std::string& what);

/// Parses one whole .npy buffer (header, then exactly the declared data bytes).
NpyArray parse_npy(const std::vector<uint8_t>& buf, const std::string& what);

/// Reads the named arrays ("data" reads "data.npy") from an .npz file.
std::map<std::string, NpyArray> read_npz(const std::string& path,
                                         const std::vector<std::string>& names);

/// The same for an archive in memory (`name` is used in messages).
std::map<std::string, NpyArray> read_npz_buffer(const void* data, size_t size,
                                                const std::string& name,
                                                const std::vector<std::string>& names);

}  // namespace octb
