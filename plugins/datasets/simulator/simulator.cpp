// OCT acquisition simulator; the model and its parameters are in docs/simulator.md.
#include "simulator.h"

#include <fmt/format.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <random>

#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/marker_geometry.h"

namespace octb {

namespace {

constexpr double kDeg = M_PI / 180.0;

// ---- random numbers: splitmix64 seeding, xoshiro256** streams ---------------
uint64_t splitmix(uint64_t& x) {
  uint64_t z = (x += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
uint64_t mix(uint64_t a, uint64_t b) {
  uint64_t s = a * 0x9E3779B97F4A7C15ull ^ b;
  return splitmix(s);
}

struct Rng {
  uint64_t s[4];
  explicit Rng(uint64_t seed) {
    for (auto& v : s) v = splitmix(seed);
  }
  static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  uint64_t next() {
    const uint64_t r = rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return r;
  }
  double uniform() { return (next() >> 11) * 0x1.0p-53; }
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
};

// 2^12 standard normals (16 KiB, stays in L1), drawn once: speckle and noise
// draw table entries by random 12-bit index.
constexpr uint64_t kNormalMask = (1u << 12) - 1;
const std::vector<float>& normal_table() {
  static const std::vector<float> t = [] {
    std::vector<float> v(kNormalMask + 1);
    std::mt19937_64 g(12345);
    std::normal_distribution<double> n(0, 1);
    for (auto& x : v) x = static_cast<float>(n(g));
    return v;
  }();
  return t;
}

// ---- geometry -----------------------------------------------------------------
struct Hit {
  double t0, t1;           // entry/exit depth along +z (mm)
  Eigen::Vector3d n0, n1;  // outward normals at entry/exit (OCT frame)
};

struct Shape {
  virtual ~Shape() = default;
  // Ray o + t d in the shape's local frame; returns entry/exit with local normals.
  virtual bool intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, Hit& h) const = 0;
};

struct Polyhedron : Shape {  // intersection of half-spaces n·p <= c
  std::vector<std::pair<Eigen::Vector3d, double>> planes;
  void add(Eigen::Vector3d n, double c) {
    double l = n.norm();
    planes.push_back({n / l, c / l});
  }
  bool intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, Hit& h) const override {
    const auto c = cross_half_spaces(planes, o, d);  // octbench/marker_geometry.h
    if (c) h = {c->t0, c->t1, c->n0, c->n1};
    return c.has_value();
  }
};

struct Sphere : Shape {
  Eigen::Vector3d c;
  double r;
  Sphere(Eigen::Vector3d c, double r) : c(c), r(r) {}
  bool intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, Hit& h) const override {
    Eigen::Vector3d oc = o - c;
    double b = oc.dot(d), q = oc.squaredNorm() - r * r, disc = b * b - q;
    if (disc <= 0) return false;
    double s = std::sqrt(disc);
    h.t0 = -b - s;
    h.t1 = -b + s;
    h.n0 = (o + h.t0 * d - c) / r;
    h.n1 = (o + h.t1 * d - c) / r;
    return true;
  }
};

struct Cylinder : Shape {  // axis along local x through p, radius r, |x - p.x| <= half
  Eigen::Vector3d p;
  double r, half;
  Cylinder(Eigen::Vector3d p, double r, double half) : p(p), r(r), half(half) {}
  bool intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, Hit& h) const override {
    Eigen::Vector3d q = o - p;
    double a = d.y() * d.y() + d.z() * d.z();
    double t0 = -1e30, t1 = 1e30;
    Eigen::Vector3d n0 = Eigen::Vector3d::Zero(), n1 = Eigen::Vector3d::Zero();
    if (a > 1e-12) {
      double b = q.y() * d.y() + q.z() * d.z(), c = q.y() * q.y() + q.z() * q.z() - r * r;
      double disc = b * b - a * c;
      if (disc <= 0) return false;
      double s = std::sqrt(disc);
      t0 = (-b - s) / a;
      t1 = (-b + s) / a;
      Eigen::Vector3d e0 = q + t0 * d, e1 = q + t1 * d;
      n0 = Eigen::Vector3d(0, e0.y(), e0.z()) / r;
      n1 = Eigen::Vector3d(0, e1.y(), e1.z()) / r;
    } else if (q.y() * q.y() + q.z() * q.z() > r * r) {
      return false;
    }
    if (std::abs(d.x()) > 1e-12) {  // end caps
      double ta = (-half - q.x()) / d.x(), tb = (half - q.x()) / d.x();
      Eigen::Vector3d na(-1, 0, 0), nb(1, 0, 0);
      if (ta > tb) {
        std::swap(ta, tb);
        std::swap(na, nb);
      }
      if (ta > t0) {
        t0 = ta;
        n0 = na;
      }
      if (tb < t1) {
        t1 = tb;
        n1 = nb;
      }
    } else if (std::abs(q.x()) > half) {
      return false;
    }
    if (t0 >= t1) return false;
    h = {t0, t1, n0, n1};
    return true;
  }
};

struct Material {
  double reflect;   // interface reflectivity (relative to a unit reflector)
  double scatter;   // bulk backscatter per mm
  double atten;     // attenuation per mm (one way)
  double specular;  // exponent on |cos| of the incidence angle
};
const Material kPom{0.9, 40.0, 25.0, 2.0};
const Material kResin{0.25, 1.5, 0.9, 2.0};
const Material kMetal{3.0, 0.0, 1e4, 8.0};
const Material kPlastic{0.3, 3.0, 2.0, 2.0};
const Material kWater{0.15, 0.02, 0.5, 12.0};
const Material kFibre{0.4, 20.0, 12.0, 1.0};
const Material kAir{0, 0, 0, 0};

struct Solid {
  std::shared_ptr<Shape> shape;
  std::vector<std::shared_ptr<Shape>> cavities;  // air inside the solid
  Material m;
  Eigen::Isometry3d pose;  // local -> OCT
  int priority = 0;
};

// Marker geometry in the marker frame (mm, z up toward the probe, base at z = 0).
std::shared_ptr<Polyhedron> marker_body(const std::string& marker) {
  auto p = std::make_shared<Polyhedron>();
  for (const auto& [n, c] : marker_half_spaces(marker)) p->add(n, c);  // octbench/marker_geometry.h
  return p;
}

std::vector<std::shared_ptr<Shape>> cavity_shapes(const std::string& marker) {
  std::vector<std::shared_ptr<Shape>> out;
  for (const auto& c : marker_cavities(marker)) {  // octbench/marker_geometry.h
    switch (c.kind) {
      case MarkerCavity::Kind::kSphere:
        out.push_back(std::make_shared<Sphere>(c.centre, c.radius));
        break;
      case MarkerCavity::Kind::kCylinderX:
        out.push_back(std::make_shared<Cylinder>(c.centre, c.radius, c.half_length));
        break;
      case MarkerCavity::Kind::kBox: {
        auto b = std::make_shared<Polyhedron>();
        for (const auto& [n, k] : c.half_spaces) b->add(n, k);
        out.push_back(b);
        break;
      }
    }
  }
  return out;
}

Eigen::Isometry3d iso(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = t;
  return T;
}

// An occluder of `type` placed at random above/around the marker (OCT frame).
Solid make_occluder(const std::string& type, Rng& rng, double top_depth) {
  using V = Eigen::Vector3d;
  Solid s;
  s.priority = 1;
  const double x = rng.uniform(-3.5, 3.5), y = rng.uniform(-3.5, 3.5);
  const double z = std::max(0.05, top_depth - rng.uniform(0.05, 0.6));
  Eigen::Matrix3d R =
      rotation_xyz_deg(V(rng.uniform(-15, 15), rng.uniform(-15, 15), rng.uniform(-180, 180)));
  auto box = [](double a, double b, double c) {
    auto p = std::make_shared<Polyhedron>();
    p->add(V(1, 0, 0), a / 2);
    p->add(V(-1, 0, 0), a / 2);
    p->add(V(0, 1, 0), b / 2);
    p->add(V(0, -1, 0), b / 2);
    p->add(V(0, 0, 1), c / 2);
    p->add(V(0, 0, -1), c / 2);
    return p;
  };
  if (type == "scalpel_blade") {
    auto p = box(5.0, 1.4, 0.06);
    p->add(V(0.3, 1, 0), 0.9);  // the cutting edge's taper
    s.shape = p;
    s.m = kMetal;
  } else if (type == "needle") {
    s.shape = std::make_shared<Cylinder>(V(0, 0, 0), 0.22, 5.0);
    s.m = kMetal;
  } else if (type == "cloth_fibre") {
    s.shape = std::make_shared<Cylinder>(V(0, 0, 0), rng.uniform(0.02, 0.05), 6.0);
    s.m = kFibre;
  } else if (type == "water_droplet") {
    const double r = rng.uniform(0.3, 0.8);
    s.shape = std::make_shared<Sphere>(V(0, 0, 0), r);
    s.m = kWater;
    R = Eigen::Matrix3d::Identity();
  } else if (type == "printed_shape") {
    s.shape = box(rng.uniform(0.8, 2.0), rng.uniform(0.8, 2.0), rng.uniform(0.3, 0.8));
    s.m = kResin;
  } else if (type == "metal_part") {
    s.shape = box(rng.uniform(1.0, 2.0), rng.uniform(0.6, 1.2), 0.5);
    s.m = kMetal;
  } else if (type == "plastic_part") {
    s.shape = std::make_shared<Cylinder>(V(0, 0, 0), rng.uniform(0.4, 0.7), 1.2);
    s.m = kPlastic;
  } else if (type == "scissors") {
    auto p = box(6.0, 0.8, 0.15);
    p->add(V(0, 1, 0.2), 0.35);
    s.shape = p;
    s.m = kMetal;
  } else {
    throw Error("unknown occluder type " + type);
  }
  s.pose = iso(R, V(x, y, z));
  return s;
}

// 10·log10(x) to about 1e-4 dB (exponent bits plus a polynomial for the mantissa).
inline float fast_db(float x) {
  uint32_t b;
  std::memcpy(&b, &x, 4);
  const float e = static_cast<float>(static_cast<int32_t>((b >> 23) & 0xFF) - 127);
  b = (b & 0x007FFFFF) | 0x3F800000;
  float m;
  std::memcpy(&m, &b, 4);    // in [1, 2)
  const float t = m - 1.0f;  // log2(m) on [1, 2): degree-5 fit, max error 3e-5
  const float l2 =
      e + (3.16815423e-05f +
           t * (1.44127084f +
                t * (-0.705719485f + t * (0.40874967f + t * (-0.187743999f + t * 0.0434343352f)))));
  return 3.0102999566f * l2;
}

struct Event {
  double t;
  int solid;
  bool enter;
  double cos_incidence;
};

}  // namespace

void apply_task_settings(SimulatorOptions& o, const nlohmann::json& s) {
  if (s.contains("acquisition")) o.acquisition = s.at("acquisition").get<std::array<int64_t, 3>>();
  o.fov_mm[1] = o.fov_mm[2] = s.value("lateral_fov_mm", o.fov_mm[2]);
  o.t_xy_mm = s.value("t_xy_mm", o.t_xy_mm);
  o.t_z_mm = s.value("t_z_mm", o.t_z_mm);
  o.theta_deg = s.value("theta_deg", o.theta_deg);
}

// ---- poses -------------------------------------------------------------------

nlohmann::json SimulatorOptions::to_json() const {
  return {{"generator", "octbench simulate"},
          {"marker", marker},
          {"occlusion", occlusion},
          {"seed", seed},
          {"acquisition", acquisition},
          {"stored", stored},
          {"fov_mm", fov_mm},
          {"t_xy_mm", t_xy_mm},
          {"t_z_mm", t_z_mm},
          {"theta_deg", theta_deg},
          {"repeat_t_mm", repeat_t_mm},
          {"repeat_theta_deg", repeat_theta_deg},
          {"axial_fwhm_um", axial_fwhm_um},
          {"lateral_fwhm_um", lateral_fwhm_um},
          {"focus_depth_mm", focus_depth_mm},
          {"rayleigh_mm", rayleigh_mm},
          {"rolloff_6db_mm", rolloff_6db_mm},
          {"noise_floor", noise_floor},
          {"dynamic_range_db", dynamic_range_db},
          {"speckle", speckle}};
}

const std::vector<std::string>& Simulator::train_object_types() {
  static const std::vector<std::string> v{"scalpel_blade", "needle", "cloth_fibre", "water_droplet",
                                          "printed_shape"};
  return v;
}
const std::vector<std::string>& Simulator::test_object_types() {
  static const std::vector<std::string> v{"metal_part", "plastic_part", "scissors"};
  return v;
}

Simulator::Simulator(const SimulatorOptions& o) : o_(o) {
  if (o.marker != "A" && o.marker != "B")
    throw InputError(fmt::format("simulate: unknown marker '{}' (markers: A, B)", o.marker));
  for (int i = 0; i < 3; ++i)
    if (o.stored[i] <= 0 || o.acquisition[i] % o.stored[i] != 0)
      throw InputError(
          fmt::format("simulate: stored size {} must divide the acquisition size {} (axis {})",
                      o.stored[i], o.acquisition[i], i));
  // The dataset's unknown fixed hexapod-to-OCT transform: hexapod z (up) is
  // OCT -z (depth); a small random misalignment and offset, drawn from the seed.
  Rng rng(mix(o.seed, 0xC0FFEE));
  Eigen::Matrix3d flip = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  Eigen::Matrix3d mis =
      rotation_xyz_deg({rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)});
  const double top = o.marker == "A" ? 2.0 : 1.9;
  h2o_ = iso(flip * mis,
             {rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 1.2 + top + rng.uniform(-0.1, 0.1)});
  pivot_ = {0, 0, 1.0};  // centre of rotation shifted into the marker (hexapod frame, mm)
}

Pose Simulator::commanded_pose(int64_t i) const {
  Rng rng(mix(o_.seed, static_cast<uint64_t>(i) * 2 + 1));
  Pose p;
  p.t = {rng.uniform(-o_.t_xy_mm, o_.t_xy_mm), rng.uniform(-o_.t_xy_mm, o_.t_xy_mm),
         rng.uniform(-o_.t_z_mm, o_.t_z_mm)};
  p.theta_deg = {rng.uniform(-o_.theta_deg, o_.theta_deg), rng.uniform(-o_.theta_deg, o_.theta_deg),
                 rng.uniform(-o_.theta_deg, o_.theta_deg)};
  return p;
}

Eigen::Vector3d Simulator::marker_to_oct(const Pose& p, const Eigen::Vector3d& x) const {
  Eigen::Vector3d h = p.rotation() * (x - pivot_) + pivot_ + p.t;
  return h2o_ * h;
}

SceneInfo Simulator::render(int64_t index, std::vector<uint8_t>& stored, bool test_objects) const {
  SceneInfo info;
  info.commanded = commanded_pose(index);
  Rng rng(mix(o_.seed, static_cast<uint64_t>(index) * 2 + 2));
  info.rendered = info.commanded;
  for (int k = 0; k < 3; ++k) {
    info.rendered.t[k] += rng.uniform(-o_.repeat_t_mm, o_.repeat_t_mm);
    info.rendered.theta_deg[k] += rng.uniform(-o_.repeat_theta_deg, o_.repeat_theta_deg);
  }
  info.test_objects = test_objects;

  std::vector<Solid> solids;
  {
    Solid m;
    m.shape = marker_body(o_.marker);
    m.cavities = cavity_shapes(o_.marker);
    m.m = o_.marker == "A" ? kPom : kResin;
    const Pose& p = info.rendered;
    // marker frame -> hexapod: R (x - c) + c + t ; then hexapod -> OCT
    Eigen::Isometry3d hex = iso(p.rotation(), pivot_ + p.t - p.rotation() * pivot_);
    m.pose = h2o_ * hex;
    solids.push_back(m);
  }
  if (o_.occlusion) {
    const auto& types = test_objects ? test_object_types() : train_object_types();
    const double top = marker_to_oct(info.rendered, {0, 0, 2.0}).z();
    const int n = 1 + static_cast<int>(rng.next() % 3);
    for (int k = 0; k < n; ++k) {
      const auto& type = types[rng.next() % types.size()];
      solids.push_back(make_occluder(type, rng, top));
      if (std::find(info.objects.begin(), info.objects.end(), type) == info.objects.end())
        info.objects.push_back(type);
    }
  }
  // Pre-invert poses for ray transforms.
  std::vector<Eigen::Isometry3d> inv;
  for (const auto& s : solids) inv.push_back(s.pose.inverse());

  const int64_t Z = o_.acquisition[0], Y = o_.acquisition[1], X = o_.acquisition[2];
  const int64_t sz = o_.stored[0], sy = o_.stored[1], sx = o_.stored[2];
  const int64_t fz = Z / sz, fy = Y / sy, fx = X / sx;
  const double dz = o_.fov_mm[0] / Z, dy = o_.fov_mm[1] / Y, dx = o_.fov_mm[2] / X;
  const double sigma_vox = o_.axial_fwhm_um / 1000.0 / 2.3548 / dz;
  // Axial PSF (on the complex field) as a short kernel.
  const int K = std::max(1, static_cast<int>(std::ceil(3 * sigma_vox)));
  std::vector<float> psf(2 * K + 1);
  for (int k = -K; k <= K; ++k)
    psf[k + K] = static_cast<float>(std::exp(-0.5 * k * k / (sigma_vox * sigma_vox)));
  // Depth-dependent system gain: confocal (Lorentzian about the focus) x SD-OCT roll-off.
  std::vector<float> gain(Z);
  for (int64_t k = 0; k < Z; ++k) {
    const double z = (k + 0.5) * dz;
    const double conf = 1.0 / (1.0 + std::pow((z - o_.focus_depth_mm) / o_.rayleigh_mm, 2));
    const double roll = std::pow(10.0, -0.6 * std::pow(z / o_.rolloff_6db_mm, 2));
    gain[k] = static_cast<float>(std::sqrt(conf * roll));  // amplitude gain
  }
  float psf_norm = 0;  // unit energy, so speckle keeps the bulk's mean intensity
  for (float p : psf) psf_norm += p * p;
  psf_norm = 1.0f / std::sqrt(psf_norm);
  const auto& table = normal_table();
  const float noise_amp = static_cast<float>(std::sqrt(o_.noise_floor / 2));
  const double db_lo = 10 * std::log10(o_.noise_floor), db_scale = 255.0 / o_.dynamic_range_db;
  const uint64_t vol_seed = mix(o_.seed, static_cast<uint64_t>(index) * 2 + 2) ^ 0x5EC7u;

  stored.assign(static_cast<size_t>(sz * sy * sx), 0);
  // Each output row (sy) is rendered by one thread from its own A-scans: the
  // result does not depend on the number of threads.
#pragma omp parallel for schedule(dynamic, 1)
  for (int64_t oy = 0; oy < sy; ++oy) {
    std::vector<float> mean(Z), re(Z), im(Z), col(Z), fr(Z + 1), fi(Z + 1),
        acc(static_cast<size_t>(sz * sx));
    std::vector<Event> events;
    std::vector<int> inside(solids.size());
    std::vector<Hit> cav;
    std::fill(acc.begin(), acc.end(), 0.f);
    for (int64_t ay = oy * fy; ay < (oy + 1) * fy; ++ay) {
      for (int64_t ax = 0; ax < X; ++ax) {
        Rng r(mix(vol_seed, static_cast<uint64_t>(ay * X + ax)));
        const Eigen::Vector3d o((ax + 0.5) * dx - o_.fov_mm[2] / 2,
                                (ay + 0.5) * dy - o_.fov_mm[1] / 2, -50.0);
        const Eigen::Vector3d d(0, 0, 1);
        // Boundary events along the beam.
        events.clear();
        for (size_t s = 0; s < solids.size(); ++s) {
          Eigen::Vector3d lo = inv[s] * o, ld = inv[s].linear() * d;
          Hit h;
          if (!solids[s].shape->intersect(lo, ld, h)) continue;
          auto cosi = [&](const Eigen::Vector3d& n) {
            return std::abs((solids[s].pose.linear() * n).z());
          };
          const double t0 = h.t0 - 50.0, t1 = h.t1 - 50.0;
          events.push_back({t0, static_cast<int>(s), true, cosi(h.n0)});
          events.push_back({t1, static_cast<int>(s), false, cosi(h.n1)});
          for (const auto& c : solids[s].cavities) {
            Hit hc;
            if (!c->intersect(lo, ld, hc)) continue;
            const double c0 = std::max(hc.t0 - 50.0, t0), c1 = std::min(hc.t1 - 50.0, t1);
            if (c0 >= c1) continue;
            events.push_back({c0, static_cast<int>(s), false, cosi(hc.n0)});
            events.push_back({c1, static_cast<int>(s), true, cosi(hc.n1)});
          }
        }
        std::sort(events.begin(), events.end(),
                  [](const Event& a, const Event& b) { return a.t < b.t; });
        // Mean backscatter per voxel, with Beer-Lambert attenuation and shadowing.
        std::fill(mean.begin(), mean.end(), 0.f);
        std::fill(re.begin(), re.end(), 0.f);
        std::fill(im.begin(), im.end(), 0.f);
        std::fill(inside.begin(), inside.end(), 0);
        double od = 0;  // one-way optical depth so far
        double t_prev = -50.0;
        auto medium = [&]() -> const Material& {
          int best = -1;
          for (size_t s = 0; s < solids.size(); ++s)
            if (inside[s] > 0 && (best < 0 || solids[s].priority >= solids[best].priority))
              best = static_cast<int>(s);
          return best < 0 ? kAir : solids[best].m;
        };
        auto fill_bulk = [&](double a_raw, double b_raw) {  // medium constant on [a_raw, b_raw)
          const Material& m = medium();
          const double a = std::max(a_raw, 0.0), b = std::min(b_raw, o_.fov_mm[0]);
          if (b > a && m.scatter > 0) {
            const int64_t k0 = static_cast<int64_t>(a / dz);
            const int64_t k1 = std::min<int64_t>(Z, static_cast<int64_t>(std::ceil(b / dz)));
            // exp(-2 optical depth) at voxel centres, stepped by a constant factor
            int64_t k = k0;
            while (k < k1 && (k + 0.5) * dz < a) ++k;
            double w = m.scatter * dz * std::exp(-2 * (od + m.atten * ((k + 0.5) * dz - a_raw)));
            const double step = std::exp(-2 * m.atten * dz);
            for (; k < k1 && (k + 0.5) * dz < b; ++k, w *= step) mean[k] += static_cast<float>(w);
          }
          od += m.atten * std::max(0.0, b_raw - a_raw);
        };
        for (const auto& e : events) {
          if (e.t > t_prev) fill_bulk(t_prev, e.t);
          if (od > 60) break;  // fully shadowed: nothing below is visible
          t_prev = std::max(t_prev, e.t);
          // Interface reflection (coherent), specular in the incidence angle.
          const Material& m = solids[e.solid].m;
          const double amp2 = m.reflect * std::pow(e.cos_incidence, m.specular) * std::exp(-2 * od);
          if (e.t >= 0 && e.t < o_.fov_mm[0] && amp2 > 0) {
            const double kz = e.t / dz - 0.5;
            const int64_t kc = static_cast<int64_t>(std::lround(kz));
            const uint64_t ph = r.next();
            const float c = std::cos((ph >> 40) * 0x1.0p-24f * 6.2831853f),
                        s = std::sin((ph >> 40) * 0x1.0p-24f * 6.2831853f);
            for (int64_t k = std::max<int64_t>(0, kc - K); k <= std::min<int64_t>(Z - 1, kc + K);
                 ++k) {
              const float w = static_cast<float>(
                  std::sqrt(amp2) * std::exp(-0.5 * (k - kz) * (k - kz) / (sigma_vox * sigma_vox)));
              re[k] += w * c;
              im[k] += w * s;
            }
          }
          inside[static_cast<size_t>(e.solid)] += e.enter ? 1 : -1;
        }
        fill_bulk(t_prev, o_.fov_mm[0]);
        // Speckle: complex Gaussian field with the bulk intensity, blurred by the axial PSF.
        if (o_.speckle) {
          // Only the span with bulk signal gets a speckle field (air A-scans skip it).
          int64_t lo = 0, hi = Z;
          while (lo < Z && mean[lo] == 0.f) ++lo;
          while (hi > lo && mean[hi - 1] == 0.f) --hi;
          for (int64_t k = lo; k < hi; k += 2) {
            const uint64_t u = r.next();
            const float a0 = std::sqrt(mean[k] * 0.5f),
                        a1 = k + 1 < Z ? std::sqrt(mean[k + 1] * 0.5f) : 0.f;
            fr[k] = a0 * table[u & kNormalMask];
            fi[k] = a0 * table[(u >> 12) & kNormalMask];
            if (k + 1 < Z) {
              fr[k + 1] = a1 * table[(u >> 24) & kNormalMask];
              fi[k + 1] = a1 * table[(u >> 36) & kNormalMask];
            }
          }
          for (int64_t k = std::max<int64_t>(0, lo - K); k < std::min<int64_t>(Z, hi + K + 1);
               ++k) {
            float sr = 0, si = 0;
            for (int j = -K; j <= K; ++j) {
              const int64_t q = k + j;
              if (q < lo || q >= hi) continue;
              sr += psf[j + K] * fr[q];
              si += psf[j + K] * fi[q];
            }
            re[k] += sr * psf_norm;
            im[k] += si * psf_norm;
          }
        } else {
          for (int64_t k = 0; k < Z; ++k)
            re[k] = std::sqrt(re[k] * re[k] + im[k] * im[k] + mean[k]), im[k] = 0;
        }
        // System gain, noise floor, log compression, area accumulation.
        uint64_t u = 0;
        for (int64_t k = 0; k < Z; ++k) {
          const float g = gain[k];
          float fre = re[k] * g, fim = im[k] * g;
          if (o_.speckle) {  // one 64-bit draw gives the noise of two voxels
            if ((k & 1) == 0) u = r.next();
            fre += noise_amp * table[u & kNormalMask];
            fim += noise_amp * table[(u >> 12) & kNormalMask];
            u >>= 24;
          }
          const float I =
              fre * fre + fim * fim + (o_.speckle ? 0.0f : static_cast<float>(o_.noise_floor));
          const float v = std::clamp(
              (fast_db(I + 1e-30f) - static_cast<float>(db_lo)) * static_cast<float>(db_scale),
              0.0f, 255.0f);
          col[k] = static_cast<float>(static_cast<int>(v));  // 8-bit quantisation (v >= 0)
        }
        // Area averaging, depth part: fz samples per stored voxel.
        float* a_col = &acc[static_cast<size_t>(ax / fx)];
        for (int64_t kz = 0, k = 0; kz < sz; ++kz) {
          float sum = 0;
          for (int64_t j = 0; j < fz; ++j, ++k) sum += col[k];
          a_col[kz * sx] += sum;
        }
      }
    }
    const float inv_n = 1.0f / static_cast<float>(fz * fy * fx);
    for (int64_t kz = 0; kz < sz; ++kz)
      for (int64_t kx = 0; kx < sx; ++kx)
        stored[static_cast<size_t>((kz * sy + oy) * sx + kx)] =
            static_cast<uint8_t>(std::lround(acc[static_cast<size_t>(kz * sx + kx)] * inv_n));
  }
  return info;
}

void simulate_dataset(const SimulatorOptions& o, int64_t count, std::array<int64_t, 3> split,
                      const std::string& path,
                      const std::function<void(int64_t, int64_t)>& progress) {
  if (split[0] + split[1] + split[2] != count)
    throw InputError(fmt::format("simulate: split {}+{}+{} does not add up to --count {}", split[0],
                                 split[1], split[2], count));
  Simulator sim(o);
  DatasetMeta meta;
  meta.shape = o.stored;
  for (int i = 0; i < 3; ++i) {
    meta.fov_mm[i] = o.fov_mm[i];
    meta.spacing_mm[i] = o.fov_mm[i] / static_cast<double>(o.stored[i]);
  }
  meta.marker = o.marker;
  meta.source = o.to_json();
  meta.source["hexapod_to_oct"] = "unknown to the learner (drawn from the seed)";
  if (o.occlusion) {
    for (const auto& t : Simulator::train_object_types()) meta.object_names.push_back(t);
    for (const auto& t : Simulator::test_object_types()) meta.object_names.push_back(t);
    meta.source["train_object_types"] = Simulator::train_object_types();
    meta.source["test_object_types"] = Simulator::test_object_types();
  }
  DatasetWriter w(path, count, meta);
  Eigen::MatrixXd poses(count, 6);
  Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic> objects =
      Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic>::Zero(
          count, static_cast<Eigen::Index>(meta.object_names.size()));
  std::vector<uint8_t> buf;
  const int64_t first_test = split[0] + split[1];
  for (int64_t i = 0; i < count; ++i) {
    auto info = sim.render(i, buf, o.occlusion && i >= first_test);
    w.write_volume(i, buf.data());
    poses.row(i) = info.commanded.vector().transpose();
    for (const auto& t : info.objects)
      for (size_t k = 0; k < meta.object_names.size(); ++k)
        if (meta.object_names[k] == t) objects(i, static_cast<Eigen::Index>(k)) = 1;
    if (progress) progress(i + 1, count);
  }
  w.set_poses(poses);
  std::vector<int64_t> tr, va, te;
  for (int64_t i = 0; i < count; ++i) (i < split[0] ? tr : i < first_test ? va : te).push_back(i);
  w.set_split("train", tr);
  w.set_split("val", va);
  w.set_split("test", te);
  if (o.occlusion) w.set_objects(objects);
  w.commit();
}

}  // namespace octb
