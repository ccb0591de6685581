// The paper's input representations (docs/representations.md):
//  vol    the volume at size x size x depth (depth area-averaged; depth 0 = size/4,
//         the paper's 64x64x16), 1 channel
//  vol2d  the same volume with slices (z-1, z, z+1) as 3 channels, for 1x3x3 kernels
//  m1     max intensity along z (x-y view), from a size^3 volume
//  m3     max intensity along z, y and x as 3 channels
//  d1     arg-max depth along z, normalised to [0, 1]
//  d3     the three normalised arg-max maps
//  md     m1 and d1 as 2 channels
// Stored volumes are uint8 [Z, Y, X]; outputs are float32 in [0, 1].
#include "octbench/representation.h"
#include "octbench/representation_ops.h"

namespace octb {

namespace {

ParamSpec size_param() {
  return ParamSpec::integer(
      "size", 64, 8, 512,
      "lateral size in voxels (vol: size x size x depth; projections from size^3)");
}

ParamSpec depth_param() {
  return ParamSpec::integer("depth", 0, 0, 512,
                            "depth samples of the volume (0: size/4, the paper's 64x64x16)")
      .with_zero_meaning("size/4");
}

int64_t volume_depth(const Params& p) {
  const int64_t d = p.get_int("depth");
  return d > 0 ? d : p.get_int("size") / 4;
}

class Vol : public Representation {
 public:
  explicit Vol(const Params& p) : size_(p.get_int("size")), depth_(volume_depth(p)) {}
  static std::string help() { return "the volume, size x size x depth (paper: 64x64x16)"; }
  static std::vector<ParamSpec> params() { return {size_param(), depth_param()}; }
  static Layout layout() { return Layout::Volume; }
  InputShape output_shape(const VolumeShape&) const override {
    return {Layout::Volume, 1, {depth_, size_, size_}};
  }
  torch::Tensor compute(const torch::Tensor& v) const override {
    return resample_volume(v, depth_, size_, size_).unsqueeze(0);
  }

 private:
  int64_t size_, depth_;
};

class Vol2d : public Representation {
 public:
  explicit Vol2d(const Params& p) : size_(p.get_int("size")), depth_(volume_depth(p)) {}
  static std::string help() {
    return "the volume with neighbouring z-slices (z-1, z, z+1) as 3 channels";
  }
  static std::vector<ParamSpec> params() { return {size_param(), depth_param()}; }
  static Layout layout() { return Layout::Slices; }
  InputShape output_shape(const VolumeShape&) const override {
    return {Layout::Slices, 3, {depth_, size_, size_}};
  }
  torch::Tensor compute(const torch::Tensor& v) const override {
    auto vol = resample_volume(v, depth_, size_, size_);
    const int64_t d = vol.size(0);
    auto idx = torch::arange(d);
    auto prev = (idx - 1).clamp_min(0), next = (idx + 1).clamp_max(d - 1);
    return torch::stack({vol.index_select(0, prev), vol, vol.index_select(0, next)}, 0);
  }

 private:
  int64_t size_, depth_;
};

// Projections from a size^3 cube. `channels` picks which maps, in order.
enum class Map { MaxZ, MaxY, MaxX, DepthZ, DepthY, DepthX };

template <int N>
class Projection : public Representation {
 public:
  Projection(const Params& p, std::array<Map, N> maps) : size_(p.get_int("size")), maps_(maps) {}
  static std::vector<ParamSpec> params() { return {size_param()}; }
  static Layout layout() { return Layout::Image; }
  InputShape output_shape(const VolumeShape&) const override {
    return {Layout::Image, N, {size_, size_}};
  }
  torch::Tensor compute(const torch::Tensor& v) const override {
    auto cube = resample_volume(v, size_, size_, size_);
    std::vector<torch::Tensor> out;
    for (Map m : maps_) {
      switch (m) {
        case Map::MaxZ:
          out.push_back(max_projection(cube, 0));
          break;
        case Map::MaxY:
          out.push_back(max_projection(cube, 1));
          break;
        case Map::MaxX:
          out.push_back(max_projection(cube, 2));
          break;
        case Map::DepthZ:
          out.push_back(argmax_depth(cube, 0));
          break;
        case Map::DepthY:
          out.push_back(argmax_depth(cube, 1));
          break;
        case Map::DepthX:
          out.push_back(argmax_depth(cube, 2));
          break;
      }
    }
    return torch::stack(out, 0).contiguous();
  }

 private:
  int64_t size_;
  std::array<Map, N> maps_;
};

struct M1 : Projection<1> {
  explicit M1(const Params& p) : Projection<1>(p, {Map::MaxZ}) {}
  static std::string help() { return "max intensity projection along z (x-y view), 1 channel"; }
};
struct M3 : Projection<3> {
  explicit M3(const Params& p) : Projection<3>(p, {Map::MaxZ, Map::MaxY, Map::MaxX}) {}
  static std::string help() { return "max intensity projections along z, y and x, 3 channels"; }
};
struct D1 : Projection<1> {
  explicit D1(const Params& p) : Projection<1>(p, {Map::DepthZ}) {}
  static std::string help() {
    return "depth (arg-max index along z, normalised to [0, 1]), 1 channel";
  }
};
struct D3 : Projection<3> {
  explicit D3(const Params& p) : Projection<3>(p, {Map::DepthZ, Map::DepthY, Map::DepthX}) {}
  static std::string help() { return "normalised arg-max maps along z, y and x, 3 channels"; }
};
struct MD : Projection<2> {
  explicit MD(const Params& p) : Projection<2>(p, {Map::MaxZ, Map::DepthZ}) {}
  static std::string help() { return "M1 and D1 as 2 channels"; }
};

}  // namespace

OCTB_REGISTER_REPRESENTATION(Vol, "vol");
OCTB_REGISTER_REPRESENTATION(Vol2d, "vol2d");
OCTB_REGISTER_REPRESENTATION(M1, "m1");
OCTB_REGISTER_REPRESENTATION(M3, "m3");
OCTB_REGISTER_REPRESENTATION(D1, "d1");
OCTB_REGISTER_REPRESENTATION(D3, "d3");
OCTB_REGISTER_REPRESENTATION(MD, "md");

}  // namespace octb
