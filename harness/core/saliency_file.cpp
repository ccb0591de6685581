#include "octbench/saliency_file.h"

#include <fmt/format.h>
#include <hdf5.h>

#include <vector>

#include "octbench/atomic_file.h"
#include "octbench/error.h"

namespace octb {

void write_saliency_h5(const std::string& path, const torch::Tensor& input,
                       const torch::Tensor& sal, const nlohmann::json& attrs) {
  AtomicFile out(path);
  const std::string& tmp = out.tmp_path();
  hid_t f = H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (f < 0) throw InputError(fmt::format("saliency: cannot create '{}'", tmp));
  auto put = [&](const char* name, const torch::Tensor& t) {
    auto c = t.to(torch::kFloat32).contiguous();
    std::vector<hsize_t> dims(c.sizes().begin(), c.sizes().end());
    hid_t sp = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
    hid_t ds = H5Dcreate2(f, name, H5T_NATIVE_FLOAT, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    herr_t rc = H5Dwrite(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, c.data_ptr<float>());
    H5Dclose(ds);
    H5Sclose(sp);
    if (rc < 0) {
      H5Fclose(f);
      throw Error(fmt::format("saliency: writing '{}' in '{}' failed (disk full?)", name, path));
    }
  };
  put("input", input);
  put("saliency", sal);
  const std::string text = attrs.dump();
  hid_t st = H5Tcopy(H5T_C_S1);
  H5Tset_size(st, text.size() + 1);
  hid_t sp = H5Screate(H5S_SCALAR);
  hid_t at = H5Acreate2(f, "octbench", st, sp, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(at, st, text.c_str());
  H5Aclose(at);
  H5Sclose(sp);
  H5Tclose(st);
  if (H5Fclose(f) < 0) throw Error(fmt::format("saliency: writing '{}' failed (disk full?)", path));
  out.commit();
}

}  // namespace octb
