// test3r metrics: Accuracy / Completion / normal consistency of any point cloud against a ground
// truth cloud, with the same code (ICP, normals, nearest neighbours) as `test3r eval`.

#include <iostream>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/eval/cloud_report.h"
#include "test3r/io/json.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace test3r::cli {
namespace {

struct MetricsArgs {
  std::string pred, gt, json;
  eval::ReconstructionOptions options;
  bool no_icp = false;
};

void RunMetrics(MetricsArgs& a) {
  if (!(a.options.icp_threshold > 0))
    Fail("--icp-threshold ", a.options.icp_threshold, ": must be > 0");
  a.options.icp = !a.no_icp;
  const eval::ReconstructionMetrics m = eval::EvaluateReconstruction(
      eval::ReadPointCloud(a.pred), eval::ReadPointCloud(a.gt), a.options);
  std::cout << eval::DescribeReconstruction(m, a.options);
  if (!a.json.empty()) WriteFileAtomic(a.json, io::DumpJson(eval::ReconstructionJson(m)) + "\n");
}

}  // namespace

void RegisterMetrics(CLI::App& app) {
  auto args = std::make_shared<MetricsArgs>();
  CLI::App* cmd = app.add_subcommand(
      "metrics",
      "Acc / Comp / NC of a point cloud against a ground truth (point-to-point ICP first, no "
      "normalisation)");
  AddOptions(*cmd, {OptionSpec{"pred", &args->pred, "predicted point cloud (.ply)"}.Required(),
                    OptionSpec{"gt", &args->gt, "ground-truth point cloud (.ply)"}.Required(),
                    OptionSpec{"icp-threshold", &args->options.icp_threshold,
                               "ICP max correspondence distance in the clouds' units (100 for "
                               "DTU's mm)"}
                        .Above(0, 1e9),
                    {"no-icp", &args->no_icp, "score the clouds as they are"},
                    OptionSpec{"json", &args->json,
                               "write acc, acc_med, comp, comp_med, nc1, nc1_med, nc2, nc2_med, "
                               "nc, nc_med (and the ICP result) here"}
                        .NoDefault()});
  cmd->callback([args] { RunMetrics(*args); });
}

}  // namespace test3r::cli
