// `octbench export --model DIR --out model.pt [--dataset FILE]`: a trained
// model as one TorchScript module for Python (torch.jit.load) or any LibTorch
// program: raw volumes as stored in the dataset in, poses in mm and degrees
// out, with the representation, the training mean, every network of the label
// split and the label scaling inside (Method::to_torchscript). The module is
// checked against the method's own predictions before it is written.
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "octbench/atomic_file.h"
#include "octbench/cli.h"
#include "octbench/dataset.h"
#include "octbench/error.h"
#include "octbench/method.h"
#include "octbench/provenance.h"
#include "octbench/read_file.h"
#include "octbench/safe_path.h"

namespace fs = std::filesystem;

namespace octb {

OCTB_CLI_COMMAND(export, "a trained model as one TorchScript file: raw volumes in, poses out")
(CLI::App& sub, const GlobalOptions&) {
  struct Args {
    std::string model, out, dataset;
    int64_t check = 20;
  };
  auto a = std::make_shared<Args>();
  sub.add_option("--model", a->model, "run or cell folder written by `octbench train` or `run`")
      ->required();
  sub.add_option("--out", a->out, "the TorchScript file to write (.pt)")->required();
  sub.add_option("--dataset", a->dataset,
                 "dataset .h5 whose stored volume shape the module takes and on whose volumes "
                 "it is checked (default: the one the model was evaluated on, from its "
                 "metrics.json)");
  sub.add_option("--check", a->check,
                 "volumes (test split first) on which the module's poses are compared with the "
                 "method's own (default 20)")
      ->check(CLI::Range(int64_t{1}, int64_t{100000}));
  return [a] {
    const fs::path model(a->model);
    const nlohmann::json metrics = read_json_or_null((model / "metrics.json").string());
    std::string dataset = a->dataset;
    if (dataset.empty()) {
      if (metrics.is_object() && metrics.contains("dataset") && metrics["dataset"].is_object() &&
          metrics["dataset"].value("path", "") != "")
        dataset = metrics["dataset"]["path"].get<std::string>();
      else
        throw InputError(fmt::format(
            "export: '{}' records no dataset (metrics.json 'dataset.path'): give --dataset FILE, "
            "a dataset whose volumes have the shape the model was trained on",
            a->model));
      if (!fs::is_regular_file(dataset))
        throw InputError(
            fmt::format("export: the dataset '{}' recorded in '{}' is gone: give --dataset FILE",
                        dataset, (model / "metrics.json").string()));
    }
    const auto method = load_trained_method(a->model);
    const auto data = Dataset::open(dataset);
    const auto stored = data->meta().shape;
    torch::jit::Module m = method->to_torchscript(stored);

    // the module against the method, on the test split's first volumes (then val, train)
    std::vector<int64_t> idx;
    for (const char* part : {"test", "val", "train"})
      for (auto i : data->split(part))
        if (static_cast<int64_t>(idx.size()) < a->check) idx.push_back(i);
    if (idx.empty())
      for (int64_t i = 0; i < data->size() && i < a->check; ++i) idx.push_back(i);
    const Eigen::MatrixXd want = method->predict(*data, idx).poses;
    std::vector<torch::Tensor> vols;
    for (auto i : idx) vols.push_back(data->volume(i));
    torch::Tensor got;
    {
      torch::NoGradGuard ng;
      got = m.forward({torch::stack(vols, 0)}).toTensor().contiguous();
    }
    double dpos = 0, dang = 0;
    auto g = got.accessor<double, 2>();
    for (size_t r = 0; r < idx.size(); ++r)
      for (int k = 0; k < 6; ++k) {
        const double d =
            std::abs(g[static_cast<int64_t>(r)][k] - want(static_cast<Eigen::Index>(r), k));
        (k < 3 ? dpos : dang) = std::max(k < 3 ? dpos : dang, d);
      }
    // one volume alone, unbatched, as a caller with one volume passes it (a batch of one may
    // take other convolution kernels than a batch of 20: the same bounds)
    {
      torch::NoGradGuard ng;
      auto one = m.forward({vols.front()}).toTensor();
      if (one.dim() != 2 || one.size(0) != 1 || one.size(1) != 6)
        throw Error("export: the module's pose for one unbatched volume is not [1, 6]");
      for (int k = 0; k < 6; ++k) {
        const double d = std::abs(one[0][k].item<double>() - g[0][k]);
        (k < 3 ? dpos : dang) = std::max(k < 3 ? dpos : dang, d);
      }
    }
    if (dpos * 1000 > 0.01 || dang > 1e-4)
      throw Error(fmt::format(
          "export: the TorchScript module's poses differ from the method's by up to {:.3g} µm "
          "and {:.3g}° on {} volumes of '{}': not written (a representation or network that "
          "branches on values cannot be traced)",
          dpos * 1000, dang, idx.size(), dataset));

    nlohmann::json info{
        {"schema_version", 1},
        {"octbench_version", octbench_version()},
        {"git_sha", git_sha()},
        {"libtorch_version", TORCH_VERSION},
        {"exported", iso_time_now()},
        {"model", fs::absolute(model).lexically_normal().string()},
        {"input",
         {{"dtype", "uint8"},
          {"shape", {"N", stored[0], stored[1], stored[2]}},
          {"axes", "N, Z (depth along the beam), Y, X"}}},
        {"output",
         {{"dtype", "float64"},
          {"columns",
           {"t_x_mm", "t_y_mm", "t_z_mm", "theta_x_deg", "theta_y_deg", "theta_z_deg"}}}},
        {"dataset",
         {{"path", fs::absolute(dataset).lexically_normal().string()},
          {"content_hash", metrics.is_object() && metrics.contains("dataset")
                               ? metrics["dataset"].value("content_hash", "")
                               : ""}}},
        {"label_max", metrics.is_object() && metrics.contains("metrics")
                          ? metrics["metrics"].value("label_max", nlohmann::json())
                          : nlohmann::json()},
        {"check",
         {{"volumes", idx.size()},
          {"max_position_difference_um", dpos * 1000},
          {"max_angle_difference_deg", dang}}}};
    torch::jit::ExtraFilesMap extra{
        {"octbench.json", info.dump(2) + "\n"},
        {"method.json", read_text((model / "model" / "method.json").string())}};
    if (metrics.is_object()) extra["metrics.json"] = metrics.dump(2) + "\n";
    std::ostringstream bytes;
    m.save(bytes, extra);
    if (const fs::path parent = fs::path(a->out).parent_path(); !parent.empty())
      fs::create_directories(parent);
    write_file_atomic(a->out, bytes.str());
    fmt::print(
        "wrote {} ({:.1f} MiB): uint8 [N, {}, {}, {}] volumes -> float64 [N, 6] poses (mm, "
        "degrees); on {} volumes of {} it differs from the method by at most {:.2g} µm and "
        "{:.2g}°\nload it in Python: torch.jit.load(\"{}\")\n",
        a->out, static_cast<double>(bytes.str().size()) / (1 << 20), stored[0], stored[1],
        stored[2], idx.size(), dataset, dpos * 1000, dang, a->out);
    return 0;
  };
}

}  // namespace octb
