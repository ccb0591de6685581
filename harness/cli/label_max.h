// --label-max: the per-component maxima of the normalised MSE, for train and evaluate.
#pragma once
#include <Eigen/Dense>
#include <string>

namespace octb {

class Dataset;

/// "a,b,c,d,e,f" (six positive numbers), or the dataset's max |label| when empty.
/// Throws InputError naming the flag otherwise.
Eigen::VectorXd parse_label_max(const std::string& s, const Dataset& d);

}  // namespace octb
