// Feature detection and rigid registration for the classical baseline.
#include "feature_registration.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <mutex>
#include <nanoflann.hpp>

#include "octbench/error.h"
#include "octbench/quantile.h"

namespace octb {

NoiseFloor estimate_noise(const uint8_t* v, int64_t n) {
  std::array<int64_t, 256> hist{};
  for (int64_t i = 0; i < n; ++i) ++hist[v[i]];
  auto quantile = [&](const std::array<int64_t, 256>& h, double q) {
    int64_t acc = 0;
    const int64_t target = static_cast<int64_t>(q * static_cast<double>(n));
    for (int k = 0; k < 256; ++k) {
      acc += h[static_cast<size_t>(k)];
      if (acc > target) return static_cast<double>(k);
    }
    return 255.0;
  };
  NoiseFloor f;
  f.median = quantile(hist, 0.5);
  std::array<int64_t, 256> dev{};
  for (int k = 0; k < 256; ++k)
    dev[static_cast<size_t>(std::abs(k - static_cast<int>(f.median)))] +=
        hist[static_cast<size_t>(k)];
  f.sigma = 1.4826 * quantile(dev, 0.5);
  return f;
}

PointCloud extract_features(const uint8_t* v, const std::array<int64_t, 3>& shape,
                            const std::array<double, 3>& sp, const FeatureOptions& o,
                            NoiseFloor* noise_out, std::vector<double>* surface,
                            std::vector<int8_t>* status) {
  const int64_t Z = shape[0], Y = shape[1], X = shape[2];
  NoiseFloor nf = estimate_noise(v, Z * Y * X);
  nf.threshold = std::max(nf.median + o.threshold_k * nf.sigma, nf.median + o.min_contrast);
  if (noise_out) *noise_out = nf;
  const double thr = nf.threshold;
  const int64_t stride = Y * X;
  std::vector<double> first(static_cast<size_t>(Y * X), std::nan(""));
  if (status) status->assign(static_cast<size_t>(Y * X), 0);
  // A bright band across most A-scans at the top (a probe reflection left by
  // the crop) is not a surface: the search starts below it.
  int64_t z0 = 0;
  while (z0 < Z) {
    int64_t bright = 0;
    for (int64_t i = 0; i < Y * X; ++i) bright += v[z0 * stride + i] > thr;
    if (bright * 2 < Y * X) break;
    ++z0;
  }
  // ... and the sample right under such a band may still hold its tail
  if (z0 > 0 && z0 < Z) ++z0;
  PointCloud deeper;
  for (int64_t y = 0; y < Y; ++y) {
    for (int64_t x = 0; x < X; ++x) {
      const uint8_t* a = v + y * X + x;
      int64_t peaks = 0;
      int64_t z = z0;
      while (z < Z && peaks < o.max_peaks) {
        while (z < Z && a[z * stride] <= thr) ++z;  // next threshold crossing
        if (z >= Z) break;
        if (z == 0) {  // bright from the first sample: the surface lies above the field of view
          if (status) (*status)[static_cast<size_t>(y * X + x)] = -1;
          break;
        }
        if (status && peaks == 0) (*status)[static_cast<size_t>(y * X + x)] = 1;
        int64_t m = z;  // climb to the local maximum
        while (m + 1 < Z && a[(m + 1) * stride] >= a[m * stride]) ++m;
        // sub-voxel depth: where the rising edge crosses half way from the
        // noise floor to the peak (linear interpolation). Unlike a parabola on
        // the peak, this does not depend on how bright the bulk below is.
        const double level = 0.5 * (nf.median + a[m * stride]);
        int64_t k = z;
        while (k < m && a[k * stride] < level) ++k;
        double pos = static_cast<double>(k);
        if (k > 0) {
          const double lo = a[(k - 1) * stride], hi = a[k * stride];
          if (hi > lo)
            pos = static_cast<double>(k - 1) + std::clamp((level - lo) / (hi - lo), 0.0, 1.0);
        }
        const double offset = pos - static_cast<double>(m);
        const double depth = (static_cast<double>(m) + 0.5 + offset) * sp[0];
        if (peaks == 0)
          first[static_cast<size_t>(y * X + x)] = depth;
        else
          deeper.emplace_back((static_cast<double>(x) + 0.5) * sp[2],
                              (static_cast<double>(y) + 0.5) * sp[1], depth);
        ++peaks;
        // the next interface starts after a dip under the threshold, at least min_gap samples on
        z = m + std::max<int64_t>(o.min_gap, 1);
        while (z < Z && a[z * stride] > thr) ++z;
      }
    }
  }
  // Surface points on steep walls (a depth step to a neighbouring A-scan above
  // max_slope lateral pitches) depend on the incidence angle, not only on the
  // pose: they are left out, the outline of each face is kept.
  PointCloud out;
  const double pitch = std::max(sp[1], sp[2]);
  const std::vector<double> map = first;
  for (int64_t y = 0; y < Y; ++y)
    for (int64_t x = 0; x < X; ++x) {
      const double d = map[static_cast<size_t>(y * X + x)];
      if (std::isnan(d)) continue;
      bool steep = false;
      const int64_t ny[4] = {y - 1, y + 1, y, y}, nx[4] = {x, x, x - 1, x + 1};
      for (int k = 0; k < 4 && !steep; ++k) {
        if (ny[k] < 0 || ny[k] >= Y || nx[k] < 0 || nx[k] >= X) continue;
        const double e = map[static_cast<size_t>(ny[k] * X + nx[k])];
        if (!std::isnan(e) && std::abs(e - d) > o.max_slope * pitch) steep = true;
      }
      if (steep) {
        first[static_cast<size_t>(y * X + x)] = std::nan("");
        continue;
      }
      out.emplace_back((static_cast<double>(x) + 0.5) * sp[2],
                       (static_cast<double>(y) + 0.5) * sp[1], d);
    }
  out.insert(out.end(), deeper.begin(), deeper.end());
  if (surface) *surface = std::move(first);
  return out;
}

PointCloud densify_surface(const std::vector<double>& depth, int64_t Y, int64_t X,
                           const std::array<double, 3>& sp, int64_t factor, double max_step_mm) {
  PointCloud out;
  if (factor < 2) return out;
  for (int64_t y = 0; y + 1 < Y; ++y)
    for (int64_t x = 0; x + 1 < X; ++x) {
      const double d00 = depth[static_cast<size_t>(y * X + x)],
                   d01 = depth[static_cast<size_t>(y * X + x + 1)];
      const double d10 = depth[static_cast<size_t>((y + 1) * X + x)],
                   d11 = depth[static_cast<size_t>((y + 1) * X + x + 1)];
      if (std::isnan(d00) || std::isnan(d01) || std::isnan(d10) || std::isnan(d11)) continue;
      const double lo = std::min({d00, d01, d10, d11}), hi = std::max({d00, d01, d10, d11});
      if (hi - lo > max_step_mm) continue;  // an edge, not one surface
      for (int64_t j = 0; j < factor; ++j)
        for (int64_t i = 0; i < factor; ++i) {
          if (i == 0 && j == 0) continue;  // the grid point itself is already in the cloud
          const double u = static_cast<double>(i) / static_cast<double>(factor),
                       w = static_cast<double>(j) / static_cast<double>(factor);
          const double d = (1 - w) * ((1 - u) * d00 + u * d01) + w * ((1 - u) * d10 + u * d11);
          out.emplace_back((static_cast<double>(x) + 0.5 + u) * sp[2],
                           (static_cast<double>(y) + 0.5 + w) * sp[1], d);
        }
    }
  return out;
}

// ---- k-d tree -----------------------------------------------------------------

namespace {
struct CloudAdaptor {
  const PointCloud* pts;
  size_t kdtree_get_point_count() const { return pts->size(); }
  double kdtree_get_pt(size_t i, size_t d) const { return (*pts)[i][static_cast<Eigen::Index>(d)]; }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;
  }
};
using KdTree =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, CloudAdaptor>,
                                        CloudAdaptor, 3>;
}  // namespace

struct FixedCloud::Tree {
  CloudAdaptor adaptor;
  KdTree index;
  explicit Tree(const PointCloud* p)
      : adaptor{p}, index(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10)) {
    index.buildIndex();
  }
};

FixedCloud::FixedCloud(PointCloud points) : points_(std::move(points)) {
  if (points_.empty()) throw Error("registration: the fixed cloud is empty");
  tree_ = std::make_unique<Tree>(&points_);
}
FixedCloud::~FixedCloud() = default;

size_t FixedCloud::knn(const Eigen::Vector3d& q, size_t k, size_t* idx, double* d2) const {
  nanoflann::KNNResultSet<double> rs(k);
  rs.init(idx, d2);
#if NANOFLANN_VERSION >= 0x150
  tree_->index.findNeighbors(rs, q.data(), nanoflann::SearchParameters());
#else
  tree_->index.findNeighbors(rs, q.data(), nanoflann::SearchParams(10));
#endif
  return rs.size();
}

std::pair<size_t, double> FixedCloud::nearest(const Eigen::Vector3d& q) const {
  size_t idx = 0;
  double d2 = 0;
  knn(q, 1, &idx, &d2);
  return {idx, d2};
}

const PointCloud& FixedCloud::normals() const {
  // computed on first use: point-to-point registration never needs them
  std::call_once(normals_once_, [this] {
    const size_t k = std::min<size_t>(8, points_.size());
    std::vector<size_t> idx(k);
    std::vector<double> d2(k);
    normals_.assign(points_.size(), Eigen::Vector3d::UnitZ());
    for (size_t i = 0; i < points_.size() && k >= 3; ++i) {
      const size_t found = knn(points_[i], k, idx.data(), d2.data());
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (size_t j = 0; j < found; ++j) mean += points_[idx[j]];
      mean /= static_cast<double>(found);
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (size_t j = 0; j < found; ++j)
        cov += (points_[idx[j]] - mean) * (points_[idx[j]] - mean).transpose();
      normals_[i] = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvectors().col(0);
    }
  });
  return normals_;
}

// ---- ICP ----------------------------------------------------------------------

namespace {

Eigen::Vector3d centroid(const PointCloud& p) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& x : p) c += x;
  return c / static_cast<double>(p.size());
}

Eigen::Matrix3d principal_axes(const PointCloud& p, const Eigen::Vector3d& c) {
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& x : p) cov += (x - c) * (x - c).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  Eigen::Matrix3d v = es.eigenvectors();
  if (v.determinant() < 0) v.col(0) *= -1;
  return v;
}

IcpResult icp_from(const PointCloud& moving, const FixedCloud& fixed, const IcpOptions& o,
                   Eigen::Isometry3d t) {
  IcpResult r;
  const size_t n = moving.size();
  std::vector<double> d2(n);
  std::vector<size_t> match(n);
  Eigen::Matrix3Xd src(3, static_cast<Eigen::Index>(n)), dst(3, static_cast<Eigen::Index>(n)),
      nrm(3, o.point_to_plane ? static_cast<Eigen::Index>(n) : 0);
  const PointCloud* normals = o.point_to_plane ? &fixed.normals() : nullptr;
  for (r.iterations = 1; r.iterations <= o.max_iterations; ++r.iterations) {
    for (size_t i = 0; i < n; ++i) {
      auto [j, e] = fixed.nearest(t * moving[i]);
      d2[i] = e;
      match[i] = j;
    }
    // robust rejection: pairs farther than max(k · median, floor) are outliers
    // (occluders, faces only this volume shows). A floor keeps the outline's
    // pairs, which hold the in-plane pose; a fixed trimmed fraction would let
    // the cloud slide along the top face until they drop out.
    const double median = std::sqrt(quantile(d2, 0.5, QuantileRule::Higher));
    const double cut = std::max(o.reject_k * median, o.reject_floor_mm);
    Eigen::Index kept = 0;
    double sum = 0;
    for (size_t i = 0; i < n; ++i) {
      if (d2[i] > cut * cut) continue;
      src.col(kept) = t * moving[i];
      dst.col(kept) = fixed.points()[match[i]];
      if (normals) nrm.col(kept) = (*normals)[match[i]];
      sum += d2[i];
      ++kept;
    }
    if (kept < 3) break;
    r.kept = static_cast<int64_t>(kept);
    r.rms_mm = std::sqrt(sum / static_cast<double>(kept));
    Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
    if (o.point_to_plane) {
      // minimise sum ((p + w×p + v − q)·n)²: rows [p×n, n], residual (p − q)·n
      Eigen::Matrix<double, 6, 6> a = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
      for (Eigen::Index k = 0; k < kept; ++k) {
        const Eigen::Vector3d p = src.col(k), q = dst.col(k), nn = nrm.col(k);
        Eigen::Matrix<double, 6, 1> row;
        row << p.cross(nn), nn;
        a += row * row.transpose();
        b += row * (p - q).dot(nn);
      }
      // damping keeps directions no normal constrains (sliding on a flat face) still
      a.diagonal().array() += 1e-9 * std::max(1.0, a.trace());
      const Eigen::Matrix<double, 6, 1> x = a.ldlt().solve(-b);
      const Eigen::Vector3d w = x.head<3>();
      if (w.norm() > 0)
        step.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
      step.translation() = x.tail<3>();
    } else {
      step = Eigen::Isometry3d(Eigen::umeyama(src.leftCols(kept), dst.leftCols(kept), false));
    }
    t = step * t;
    double moved = 0;
    for (Eigen::Index k = 0; k < kept; k += std::max<Eigen::Index>(1, kept / 64))
      moved = std::max(moved, (step * src.col(k) - src.col(k)).norm());
    if (moved < o.tolerance_mm) {
      r.converged = true;
      break;
    }
  }
  r.iterations = std::min(r.iterations, o.max_iterations);
  r.transform = t;
  return r;
}

}  // namespace

IcpResult register_icp(const PointCloud& moving, const FixedCloud& fixed, const IcpOptions& o) {
  if (moving.size() < 3) throw Error("registration: fewer than 3 moving points");
  const Eigen::Vector3d cm = centroid(moving), cf = centroid(fixed.points());
  // seed 1: centroids
  Eigen::Isometry3d t0 = Eigen::Isometry3d::Identity();
  t0.translation() = cf - cm;
  auto angle_deg = [](const IcpResult& r) {
    return Eigen::AngleAxisd(r.transform.linear()).angle() * 180 / M_PI;
  };
  IcpResult best = icp_from(moving, fixed, o, t0);
  best.seed = "centroid";
  // seed 2: principal axes, the sign choice (det +1) closest to the identity
  const Eigen::Matrix3d vm = principal_axes(moving, cm), vf = principal_axes(fixed.points(), cf);
  Eigen::Matrix3d rbest = Eigen::Matrix3d::Identity();
  double tr = -10;
  for (int s = 0; s < 4; ++s) {
    Eigen::Vector3d sign(s & 1 ? -1 : 1, s & 2 ? -1 : 1, 1);
    sign(2) = sign(0) * sign(1);
    const Eigen::Matrix3d r = vf * sign.asDiagonal() * vm.transpose();
    if (r.trace() > tr) {
      tr = r.trace();
      rbest = r;
    }
  }
  Eigen::Isometry3d t1 = Eigen::Isometry3d::Identity();
  t1.linear() = rbest;
  t1.translation() = cf - rbest * cm;
  if (!rbest.isApprox(Eigen::Matrix3d::Identity(), 1e-6)) {
    IcpResult r = icp_from(moving, fixed, o, t1);
    r.seed = "principal-axes";
    // the better fit among plausible rotations: more pairs kept, then the lower RMS
    const bool r_ok = angle_deg(r) <= o.max_rotation_deg,
               best_ok = angle_deg(best) <= o.max_rotation_deg;
    if ((r_ok && !best_ok) || (r_ok == best_ok && (r.kept > best.kept || (r.kept == best.kept &&
                                                                          r.rms_mm < best.rms_mm))))
      best = r;
  }
  best.plausible = angle_deg(best) <= o.max_rotation_deg;
  return best;
}

// ---- AX = XB ------------------------------------------------------------------

namespace {
// The rotation nearest to m (Frobenius): U diag(1, 1, ±1) Vᵀ from m's SVD.
Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  return svd.matrixU() * d * svd.matrixV().transpose();
}
}  // namespace

double median_of(std::vector<double> v) {
  return quantile(std::move(v), 0.5, QuantileRule::Higher);
}

Eigen::Isometry3d solve_ax_xb(const std::vector<Eigen::Isometry3d>& a,
                              const std::vector<Eigen::Isometry3d>& b) {
  if (a.size() != b.size() || a.size() < 3)
    throw Error("hand-eye calibration needs at least 3 pose pairs");
  // rotation: log(R_A) = R_X log(R_B)
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < a.size(); ++i) {
    Eigen::AngleAxisd aa(a[i].linear()), ab(b[i].linear());
    h += (ab.angle() * ab.axis()) * (aa.angle() * aa.axis()).transpose();
  }
  const Eigen::Matrix3d rx = nearest_rotation(h.transpose());
  // translation: (R_A − I) t_X = R_X t_B − t_A
  Eigen::MatrixXd m(3 * a.size(), 3);
  Eigen::VectorXd rhs(3 * a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    const auto k = static_cast<Eigen::Index>(3 * i);
    m.block<3, 3>(k, 0) = a[i].linear() - Eigen::Matrix3d::Identity();
    rhs.segment<3>(k) = rx * b[i].translation() - a[i].translation();
  }
  Eigen::Isometry3d x = Eigen::Isometry3d::Identity();
  x.linear() = rx;
  x.translation() = m.colPivHouseholderQr().solve(rhs);
  return x;
}

std::pair<Eigen::Isometry3d, Eigen::Isometry3d> solve_ax_yb(
    const std::vector<Eigen::Isometry3d>& t, const std::vector<Eigen::Isometry3d>& h) {
  if (t.size() != h.size() || t.size() < 3)
    throw Error("the marker and hexapod calibration needs at least 3 pose pairs");
  std::vector<Eigen::Isometry3d> a, b;
  for (size_t i = 1; i < t.size(); ++i) {
    a.push_back(t[i] * t[0].inverse());
    b.push_back(h[i] * h[0].inverse());
  }
  Eigen::Isometry3d x = a.size() >= 3 ? solve_ax_xb(a, b) : Eigen::Isometry3d::Identity();
  // rotations: R_T = R_X R_H R_Y, alternating the two projected means
  Eigen::Matrix3d rx = x.linear(), ry = Eigen::Matrix3d::Identity();
  for (int it = 0; it < 200; ++it) {
    Eigen::Matrix3d sy = Eigen::Matrix3d::Zero(), sx = Eigen::Matrix3d::Zero();
    for (size_t i = 0; i < t.size(); ++i)
      sy += h[i].linear().transpose() * rx.transpose() * t[i].linear();
    ry = nearest_rotation(sy);
    for (size_t i = 0; i < t.size(); ++i)
      sx += t[i].linear() * ry.transpose() * h[i].linear().transpose();
    const Eigen::Matrix3d next = nearest_rotation(sx);
    const double change = Eigen::AngleAxisd(next * rx.transpose()).angle();
    rx = next;
    if (change < 1e-13) break;
  }
  // translations, linear given the rotations: t_T - R_X t_H = R_X R_H t_Y + t_X
  Eigen::MatrixXd m(3 * t.size(), 6);
  Eigen::VectorXd rhs(3 * t.size());
  for (size_t i = 0; i < t.size(); ++i) {
    const auto k = static_cast<Eigen::Index>(3 * i);
    m.block<3, 3>(k, 0) = Eigen::Matrix3d::Identity();
    m.block<3, 3>(k, 3) = rx * h[i].linear();
    rhs.segment<3>(k) = t[i].translation() - rx * h[i].translation();
  }
  const Eigen::VectorXd sol = m.colPivHouseholderQr().solve(rhs);
  x = Eigen::Isometry3d::Identity();
  x.linear() = rx;
  x.translation() = sol.head<3>();
  Eigen::Isometry3d y = Eigen::Isometry3d::Identity();
  y.linear() = ry;
  y.translation() = sol.tail<3>();
  return {x, y};
}

}  // namespace octb
