#include "marker_model.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "feature_registration.h"

namespace octb {

std::optional<MarkerModel> MarkerModel::builtin(const std::string& marker) {
  auto h = marker_half_spaces(marker);
  if (h.empty()) return std::nullopt;
  return MarkerModel(std::move(h), marker_cavities(marker));
}

MarkerModel::MarkerModel(std::vector<std::pair<Eigen::Vector3d, double>> half_spaces,
                         std::vector<MarkerCavity> cavities)
    : cavities_(std::move(cavities)) {
  for (const auto& [n, c] : half_spaces) {
    const double l = n.norm();
    planes_.push_back({n / l, c / l});
  }
  for (auto& cav : cavities_)
    for (auto& [n, c] : cav.half_spaces) {
      const double l = n.norm();
      n /= l;
      c /= l;
    }
  for (const auto& c : corners()) {
    bool on_top = false;
    for (const auto& [n, d] : planes_)
      on_top = on_top || (n.z() > 0.7 && std::abs(n.dot(c) - d) < 1e-7);
    if (on_top) top_.push_back(c);
  }
}

double MarkerModel::cavity_distance(const Eigen::Vector3d& q) const {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& c : cavities_) {
    double d = 0;
    switch (c.kind) {
      case MarkerCavity::Kind::kSphere:
        d = std::abs((q - c.centre).norm() - c.radius);
        break;
      case MarkerCavity::Kind::kCylinderX: {
        const Eigen::Vector3d e = q - c.centre;
        const double radial = std::hypot(e.y(), e.z()) - c.radius,
                     along = std::abs(e.x()) - c.half_length;
        d = along <= 0 ? std::abs(radial) : (radial <= 0 ? along : std::hypot(radial, along));
        break;
      }
      case MarkerCavity::Kind::kBox: {
        double m = -std::numeric_limits<double>::infinity();
        for (const auto& [n, k] : c.half_spaces) m = std::max(m, n.dot(q) - k);
        d = std::abs(m);
        break;
      }
    }
    best = std::min(best, d);
  }
  return best;
}

std::pair<size_t, double> MarkerModel::active_face(const Eigen::Vector3d& q) const {
  size_t best = 0;
  double d = -std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < planes_.size(); ++k) {
    const double e = planes_[k].first.dot(q) - planes_[k].second;
    if (e > d) {
      d = e;
      best = k;
    }
  }
  return {best, d};
}

double MarkerModel::distance(const Eigen::Vector3d& q) const { return active_face(q).second; }

std::vector<Eigen::Vector3d> MarkerModel::corners(
    const std::vector<std::pair<Eigen::Vector3d, double>>& extra) const {
  std::vector<std::pair<Eigen::Vector3d, double>> p = planes_;
  for (const auto& [n, c] : extra) p.push_back({n / n.norm(), c / n.norm()});
  std::vector<Eigen::Vector3d> out;
  const size_t m = p.size();
  for (size_t i = 0; i < m; ++i)
    for (size_t j = i + 1; j < m; ++j)
      for (size_t k = j + 1; k < m; ++k) {
        Eigen::Matrix3d a;
        a.row(0) = p[i].first.transpose();
        a.row(1) = p[j].first.transpose();
        a.row(2) = p[k].first.transpose();
        if (std::abs(a.determinant()) < 1e-9) continue;
        const Eigen::Vector3d x =
            a.partialPivLu().solve(Eigen::Vector3d(p[i].second, p[j].second, p[k].second));
        bool inside = true;
        for (size_t q = 0; q < m && inside; ++q) inside = p[q].first.dot(x) <= p[q].second + 1e-9;
        if (inside) out.push_back(x);
      }
  return out;
}

std::vector<Eigen::Vector2d> convex_hull_2d(std::vector<Eigen::Vector2d> pts) {
  std::sort(pts.begin(), pts.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  if (pts.size() < 3) return pts;
  auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a - o).x() * (b - o).y() - (a - o).y() * (b - o).x();
  };
  std::vector<Eigen::Vector2d> h(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    while (k >= 2 && cross(h[k - 2], h[k - 1], pts[i]) <= 1e-12) --k;
    h[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(h[k - 2], h[k - 1], pts[i - 1]) <= 1e-12) --k;
    h[k++] = pts[i - 1];
  }
  h.resize(k - 1);
  return h;
}

double polygon_distance(const std::vector<Eigen::Vector2d>& hull, const Eigen::Vector2d& p) {
  if (hull.size() < 3) return std::numeric_limits<double>::infinity();
  double best = std::numeric_limits<double>::infinity();
  bool inside = true;
  for (size_t i = 0; i < hull.size(); ++i) {
    const Eigen::Vector2d a = hull[i], b = hull[(i + 1) % hull.size()], e = b - a;
    const double cr = e.x() * (p - a).y() - e.y() * (p - a).x();  // > 0: left of the edge (inside)
    if (cr < 0) inside = false;
    const double t = std::clamp((p - a).dot(e) / e.squaredNorm(), 0.0, 1.0);
    best = std::min(best, (a + t * e - p).norm());
  }
  return inside ? -best : best;
}

MarkerView marker_view(const uint8_t* v, const std::array<int64_t, 3>& shape,
                       const std::array<double, 3>& sp, const std::vector<double>& depth,
                       const std::vector<int8_t>& status, double noise_median,
                       std::array<int64_t, 2> acquired_per_stored) {
  const int64_t Z = shape[0], Y = shape[1], X = shape[2], n = Y * X;
  auto at = [&](int64_t y, int64_t x) { return static_cast<size_t>(y * X + x); };
  auto in = [&](int64_t y, int64_t x) { return y >= 0 && y < Y && x >= 0 && x < X; };
  // top: a surface point off the steep walls; interior: top with 8 top neighbours
  std::vector<uint8_t> top(static_cast<size_t>(n), 0), interior(static_cast<size_t>(n), 0);
  for (int64_t i = 0; i < n; ++i)
    top[static_cast<size_t>(i)] =
        status[static_cast<size_t>(i)] == 1 && std::isfinite(depth[static_cast<size_t>(i)]);
  for (int64_t y = 0; y < Y; ++y)
    for (int64_t x = 0; x < X; ++x) {
      bool all = top[at(y, x)];
      for (int64_t dy = -1; dy <= 1 && all; ++dy)
        for (int64_t dx = -1; dx <= 1 && all; ++dx)
          all = in(y + dy, x + dx) && top[at(y + dy, x + dx)];
      interior[at(y, x)] = all;
    }
  // brightest sample above the noise median within 1.5 samples of depth d
  auto peak = [&](int64_t y, int64_t x, double d) {
    const double zc = d / sp[0] - 0.5;
    double m = 0;
    for (int64_t z = std::max<int64_t>(0, static_cast<int64_t>(std::floor(zc - 1.5)));
         z <= std::min<int64_t>(Z - 1, static_cast<int64_t>(std::ceil(zc + 1.5))); ++z)
      m = std::max(m, v[z * n + y * X + x] - noise_median);
    return m;
  };
  // Coverage of the top faces near their outline: the peak at the depth the
  // neighbouring top surface predicts there (a local plane), over the median
  // peak of interior A-scans within 3 pitches. Sub-A-scans that miss the top
  // (air, or a wall entered deeper) add nothing at that depth.
  std::vector<double> cover(static_cast<size_t>(n), std::nan(""));
  std::vector<uint8_t> band(static_cast<size_t>(n), 0);
  std::vector<double> local;
  for (int64_t y = 0; y < Y; ++y)
    for (int64_t x = 0; x < X; ++x) {
      if (status[at(y, x)] < 0) continue;
      if (interior[at(y, x)]) {
        cover[at(y, x)] = 1;
        continue;
      }
      Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
      Eigen::Vector3d b = Eigen::Vector3d::Zero();
      int64_t k = 0;
      for (int64_t dy = -2; dy <= 2; ++dy)
        for (int64_t dx = -2; dx <= 2; ++dx)
          if (in(y + dy, x + dx) && top[at(y + dy, x + dx)]) {
            const Eigen::Vector3d r(1, static_cast<double>(dx), static_cast<double>(dy));
            a += r * r.transpose();
            b += r * depth[at(y + dy, x + dx)];
            ++k;
          }
      if (k < 3 || std::abs(a.determinant()) < 1e-6) continue;
      local.clear();
      for (int64_t dy = -3; dy <= 3; ++dy)
        for (int64_t dx = -3; dx <= 3; ++dx)
          if (in(y + dy, x + dx) && interior[at(y + dy, x + dx)])
            local.push_back(peak(y + dy, x + dx, depth[at(y + dy, x + dx)]));
      if (local.empty()) continue;
      const double ref = median_of(local);
      if (ref <= 0) continue;
      const double d = a.ldlt().solve(b)(0);
      cover[at(y, x)] = std::clamp(peak(y, x, d) / ref, 0.0, 1.0);
      band[at(y, x)] = 1;
    }
  MarkerView out;
  out.pitch_mm = {sp[1], sp[2]};
  out.grid = {Y, X};
  out.depth_mm = static_cast<double>(Z) * sp[0];
  out.axial_mm = sp[0];
  out.empty.resize(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i)
    out.empty[static_cast<size_t>(i)] = status[static_cast<size_t>(i)] == 0;
  out.acquired_per_stored = {std::max<int64_t>(1, acquired_per_stored[0]),
                             std::max<int64_t>(1, acquired_per_stored[1])};
  for (int64_t y = 0; y < Y; ++y)
    for (int64_t x = 0; x < X; ++x) {
      const Eigen::Vector2d c((static_cast<double>(x) + 0.5) * sp[2],
                              (static_cast<double>(y) + 0.5) * sp[1]);
      if (band[at(y, x)]) out.coverage.emplace_back(c, cover[at(y, x)]);
      if (top[at(y, x)]) {
        bool inner = true;
        const int64_t ny[4] = {y - 1, y + 1, y, y}, nx[4] = {x, x, x - 1, x + 1};
        for (int k = 0; k < 4 && inner; ++k) inner = in(ny[k], nx[k]) && top[at(ny[k], nx[k])];
        if (inner) out.surface.emplace_back(c.x(), c.y(), depth[at(y, x)]);
      }
      const double fa = cover[at(y, x)];
      if (std::isnan(fa)) continue;
      const int64_t ny[2] = {y, y + 1}, nx[2] = {x + 1, x};
      for (int k = 0; k < 2; ++k) {
        if (!in(ny[k], nx[k])) continue;
        const double fb = cover[at(ny[k], nx[k])];
        if (std::isnan(fb) || (fa >= 0.5) == (fb >= 0.5)) continue;
        if (!band[at(y, x)] && !band[at(ny[k], nx[k])]) continue;
        const double t = (fa - 0.5) / (fa - fb);
        const Eigen::Vector2d cb((static_cast<double>(nx[k]) + 0.5) * sp[2],
                                 (static_cast<double>(ny[k]) + 0.5) * sp[1]);
        out.outline.push_back(c + t * (cb - c));
      }
    }
  return out;
}

namespace {

Eigen::Isometry3d exp_se3(const Eigen::Matrix<double, 6, 1>& d) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d w = d.head<3>();
  if (w.norm() > 0) t.linear() = Eigen::AngleAxisd(w.norm(), w / w.norm()).toRotationMatrix();
  t.translation() = d.tail<3>();
  return t;
}

// The outline of the top faces along OCT z.
std::vector<Eigen::Vector2d> outline_of(const std::vector<Eigen::Vector3d>& top,
                                        const Eigen::Isometry3d& t) {
  std::vector<Eigen::Vector2d> p;
  p.reserve(top.size());
  for (const auto& c : top) p.push_back((t * c).head<2>());
  return convex_hull_2d(std::move(p));
}

double robust_spread(std::vector<double> r, double floor) {
  if (r.empty()) return floor;
  for (auto& x : r) x = std::abs(x);
  return std::max(floor, 1.4826 * median_of(std::move(r)));
}

}  // namespace

std::string FitCheck::contradiction(double k) const {
  if (empty_share() > k)
    return fmt::format("{} of the {} A-scans under its top show nothing", covered_empty, covered);
  if (outside_share() > k)
    return fmt::format("{} of the {} top-face points lie outside its top", surface_outside,
                       surface);
  if (far_share() > k)
    return fmt::format("{} of the {} top-face points lie off its faces", surface_far, surface);
  if (k < 1 && static_cast<double>(covered) < k * static_cast<double>(surface))
    return fmt::format(
        "its top covers {} A-scans in the depth range, the view shows {} top-face "
        "points",
        covered, surface);
  return {};
}

FitCheck check_fit(const MarkerModel& model, const MarkerView& view,
                   const Eigen::Isometry3d& model_to_oct) {
  const auto hull = outline_of(model.top_corners(), model_to_oct);
  const double pitch = std::max(view.pitch_mm[0], view.pitch_mm[1]);
  const Eigen::Isometry3d inv = model_to_oct.inverse();
  const Eigen::Vector3d dq = inv.linear() * Eigen::Vector3d::UnitZ();  // the beam, model frame
  FitCheck c;
  for (int64_t y = 0; y < view.grid[0]; ++y)
    for (int64_t x = 0; x < view.grid[1]; ++x) {
      const Eigen::Vector2d a((static_cast<double>(x) + 0.5) * view.pitch_mm[1],
                              (static_cast<double>(y) + 0.5) * view.pitch_mm[0]);
      if (polygon_distance(hull, a) > -pitch) continue;
      // the depth where the beam enters the body
      const auto hit =
          cross_half_spaces(model.planes(), inv * Eigen::Vector3d(a.x(), a.y(), 0), dq);
      if (!hit || hit->t0 < 2 * view.axial_mm || hit->t0 > view.depth_mm - 2 * view.axial_mm)
        continue;
      ++c.covered;
      c.covered_empty += view.empty[static_cast<size_t>(y * view.grid[1] + x)];
    }
  c.surface = static_cast<int64_t>(view.surface.size());
  for (const auto& p : view.surface) {
    c.surface_outside += polygon_distance(hull, p.head<2>()) > pitch;
    c.surface_far += std::abs(model.distance(inv * p)) > pitch;
  }
  return c;
}

ModelFitResult fit_marker_model(const MarkerModel& model, const MarkerView& view,
                                const Eigen::Isometry3d& start, const ModelFitOptions& o) {
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  const std::vector<Eigen::Vector3d>& top = model.top_corners();
  const size_t ni = model.has_cavities() ? view.interfaces.size() : 0;
  // three groups of residuals (mm), each weighted by its own robust spread:
  // 0 surface points to the faces, 1 the outline (stage 1: outline points to
  // the top outline; later stages: the A-scans' coverage), 2 interface points
  // to the cavities
  using Groups = std::array<std::vector<double>, 3>;
  // sub-A-scan offsets within a stored A-scan, and the logistic ramp width
  std::vector<Eigen::Vector2d> sub;
  const auto [fy, fx] = view.acquired_per_stored;
  for (int64_t j = 0; j < fy; ++j)
    for (int64_t i = 0; i < fx; ++i)
      sub.emplace_back(
          ((static_cast<double>(i) + 0.5) / static_cast<double>(fx) - 0.5) * view.pitch_mm[1],
          ((static_cast<double>(j) + 0.5) / static_cast<double>(fy) - 0.5) * view.pitch_mm[0]);
  const double sub_pitch = std::min(view.pitch_mm[0] / static_cast<double>(fy),
                                    view.pitch_mm[1] / static_cast<double>(fx));
  double ramp = sub_pitch;
  const double pitch = std::max(view.pitch_mm[0], view.pitch_mm[1]);
  int stage = 1;
  // coverage residual of A-scan i, in mm of edge shift (× the stored pitch);
  // `near` (if given) tells whether any sub-A-scan lies within 8 ramps of the outline
  auto coverage_residual = [&](const std::vector<Eigen::Vector2d>& hull, size_t i,
                               bool* near = nullptr) {
    double c = 0;
    if (near) *near = false;
    for (const auto& o : sub) {
      const double d = polygon_distance(hull, view.coverage[i].first + o);
      if (near && std::abs(d) < 8 * ramp) *near = true;
      c += 1.0 / (1.0 + std::exp(std::clamp(d / ramp, -50.0, 50.0)));
    }
    return (view.coverage[i].second - c / static_cast<double>(sub.size())) * pitch;
  };
  // group 1 at pose t; `near` (stage 2 on, if given) receives the A-scans with a slope
  auto outline_residuals = [&](const Eigen::Isometry3d& t, std::vector<double>& r,
                               std::vector<size_t>* near = nullptr) {
    const auto hull = outline_of(top, t);
    if (stage == 1) {
      r.resize(view.outline.size());
      for (size_t i = 0; i < view.outline.size(); ++i)
        r[i] = polygon_distance(hull, view.outline[i]);
      return;
    }
    r.resize(view.coverage.size());
    if (near) near->clear();
    for (size_t i = 0; i < view.coverage.size(); ++i) {
      bool slope = false;
      r[i] = coverage_residual(hull, i, near ? &slope : nullptr);
      if (slope) near->push_back(i);
    }
  };
  auto cavity_residuals = [&](const Eigen::Isometry3d& t, std::vector<double>& r) {
    const Eigen::Isometry3d inv = t.inverse();
    r.resize(ni);
    for (size_t i = 0; i < ni; ++i) r[i] = model.cavity_distance(inv * view.interfaces[i]);
  };
  auto residuals = [&](const Eigen::Isometry3d& t, Groups& r, std::vector<size_t>* near = nullptr) {
    const Eigen::Isometry3d inv = t.inverse();
    r[0].resize(view.surface.size());
    for (size_t i = 0; i < view.surface.size(); ++i)
      r[0][i] = model.distance(inv * view.surface[i]);
    outline_residuals(t, r[1], near);
    cavity_residuals(t, r[2]);
  };
  // central differences of f (n residuals at a pose) about t, one column per update direction
  auto numeric_jacobian =
      [](const Eigen::Isometry3d& t, size_t n,
         const std::function<void(const Eigen::Isometry3d&, std::vector<double>&)>& f) {
        Eigen::MatrixXd j(static_cast<Eigen::Index>(n), 6);
        std::vector<double> rp, rm;
        const double step = 1e-5;
        for (int k = 0; k < 6; ++k) {
          Vec6 d = Vec6::Zero();
          d(k) = step;
          f(t * exp_se3(d), rp);
          f(t * exp_se3(-d), rm);
          for (size_t i = 0; i < n; ++i)
            j(static_cast<Eigen::Index>(i), k) = (rp[i] - rm[i]) / (2 * step);
        }
        return j;
      };
  const std::array<double, 3> floors{1e-3, 2e-3, 1e-3};  // spreads below these are not believed
  auto huber = [](double r, double s) {                  // cost and IRLS weight at 2 spreads
    const double a = std::abs(r) / s, k = 2;
    return a <= k ? std::make_pair(0.5 * a * a, 1.0) : std::make_pair(k * a - 0.5 * k * k, k / a);
  };
  auto spreads = [&](const Groups& r) {
    std::array<double, 3> s{};
    for (int g = 0; g < 3; ++g) s[g] = robust_spread(r[g], floors[g]);
    return s;
  };
  auto cost_of = [&](const Groups& r, const std::array<double, 3>& s) {
    double c = 0;
    for (int g = 0; g < 3; ++g)
      for (double x : r[g]) c += std::isfinite(x) ? huber(x, s[g]).first : 1e6;
    return c;
  };
  ModelFitResult res;
  Eigen::Isometry3d t = start;
  Groups r, r2;
  std::vector<size_t> active;  // coverage A-scans where the ramp has a slope
  // stage 1: outline points; stages 2-5: coverage, the ramp narrowed from one
  // acquired pitch to a twentieth of it (wide ramps first: fewer local minima)
  const double ramps[4] = {1.0, 0.45, 0.2, 0.05};
  for (stage = 1; stage <= 5; ++stage) {
    if (stage >= 2 && (view.coverage.empty() || view.outline.empty())) break;
    if (stage >= 2) ramp = ramps[stage - 2] * sub_pitch;
    double lambda = 1e-3;
    res.converged = false;
    for (int64_t it = 0; it < o.max_iterations; ++it) {
      residuals(t, r, &active);
      const auto sp = spreads(r);
      const double cost = cost_of(r, sp);
      Mat6 h = Mat6::Zero();
      Vec6 g = Vec6::Zero();
      auto add = [&](const Vec6& j, double x, double s) {
        if (!std::isfinite(x) || !j.allFinite()) return;
        const double w = huber(x, s).second / (s * s);
        h += w * j * j.transpose();
        g += w * j * x;
      };
      const Eigen::Isometry3d inv = t.inverse();
      for (size_t i = 0; i < view.surface.size();
           ++i) {  // analytic: r = n·q - c at the active face, q = T⁻¹p
        const Eigen::Vector3d q = inv * view.surface[i];
        const Eigen::Vector3d& n = model.planes()[model.active_face(q).first].first;
        Vec6 j;
        j.head<3>() = -q.cross(n);
        j.tail<3>() = -n;
        add(j, r[0][i], sp[0]);
      }
      // numeric: the outline points (stage 1) or the coverage where the ramp has
      // a slope (later stages), and the cavities
      if (stage == 1 && !r[1].empty()) {
        const Eigen::MatrixXd jo = numeric_jacobian(
            t, r[1].size(),
            [&](const Eigen::Isometry3d& p, std::vector<double>& x) { outline_residuals(p, x); });
        for (size_t i = 0; i < r[1].size(); ++i)
          add(jo.row(static_cast<Eigen::Index>(i)).transpose(), r[1][i], sp[1]);
      } else if (stage >= 2) {
        const Eigen::MatrixXd jc = numeric_jacobian(
            t, active.size(), [&](const Eigen::Isometry3d& p, std::vector<double>& x) {
              const auto hull = outline_of(top, p);
              x.resize(active.size());
              for (size_t a = 0; a < active.size(); ++a) x[a] = coverage_residual(hull, active[a]);
            });
        for (size_t a = 0; a < active.size(); ++a)
          add(jc.row(static_cast<Eigen::Index>(a)).transpose(), r[1][active[a]], sp[1]);
      }
      if (ni > 0) {
        const Eigen::MatrixXd jv = numeric_jacobian(t, ni, cavity_residuals);
        for (size_t i = 0; i < ni; ++i)
          add(jv.row(static_cast<Eigen::Index>(i)).transpose(), r[2][i], sp[2]);
      }
      bool improved = false;
      for (int tries = 0; tries < 8 && !improved; ++tries) {
        Mat6 a = h;
        for (int k = 0; k < 6; ++k) a(k, k) += lambda * std::max(h(k, k), 1e-9);
        const Vec6 delta = a.ldlt().solve(-g);
        if (!delta.allFinite()) {
          lambda *= 10;
          continue;
        }
        const Eigen::Isometry3d cand = t * exp_se3(delta);
        residuals(cand, r2);
        if (cost_of(r2, sp) <= cost) {
          improved = true;
          t = cand;
          lambda = std::max(1e-7, lambda / 3);
          ++res.iterations;
          if (delta.head<3>().norm() < 1e-8 && delta.tail<3>().norm() < 1e-7) res.converged = true;
        } else {
          lambda *= 4;
        }
      }
      if (!improved) res.converged = true;  // no step lowers the cost: a minimum at this scale
      if (res.converged) break;
    }
  }
  stage = 1;
  residuals(t, r);
  const auto sp = spreads(r);
  auto rms = [](const std::vector<double>& x, double s) {
    double a = 0;
    int64_t k = 0;
    for (double v : x)
      if (std::abs(v) <= 3 * s) a += v * v, ++k;
    return k ? std::sqrt(a / static_cast<double>(k)) : 0.0;
  };
  res.surface_rms_mm = rms(r[0], sp[0]);
  res.outline_rms_mm = rms(r[1], sp[1]);
  res.interface_rms_mm = rms(r[2], sp[2]);
  res.cost = cost_of(r, {1e-2, 2e-2, 1e-2});  // fixed scales: comparable between starts
  res.model_to_oct = t;
  return res;
}

}  // namespace octb
