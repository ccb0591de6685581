#include "label_max.h"

#include <fmt/format.h>

#include <cstdio>

#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/evaluation.h"

namespace octb {

Eigen::VectorXd parse_label_max(const std::string& s, const Dataset& d) {
  if (s.empty()) return label_maxima(d.poses());
  Eigen::VectorXd v(6);
  if (std::sscanf(s.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf", &v(0), &v(1), &v(2), &v(3), &v(4), &v(5)) !=
          6 ||
      (v.array() <= 0).any())
    throw InputError(fmt::format("--label-max '{}' must be six positive numbers", s));
  return v;
}

}  // namespace octb
