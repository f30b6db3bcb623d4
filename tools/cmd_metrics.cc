// test3r metrics: Accuracy / Completion / normal consistency of any point cloud against a ground
// truth cloud, with the same code (ICP, normals, nearest neighbours) as `test3r eval`.

#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "test3r/eval/metrics.h"
#include "test3r/io/json.h"
#include "test3r/io/ply.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace test3r::cli {

namespace {

struct MetricsArgs {
  std::string pred, gt, json;
  eval::ReconstructionOptions options;
  bool no_icp = false;
};

std::vector<eval::Point3> ReadCloud(const std::string& path) {
  const io::PointCloud c = io::ReadPly(path);
  if (c.size() == 0) Fail(path, ": the point cloud is empty");
  std::vector<eval::Point3> pts(c.size());
  for (size_t i = 0; i < c.size(); ++i) pts[i] = {c.xyz[3 * i], c.xyz[3 * i + 1], c.xyz[3 * i + 2]};
  return pts;
}

void RunMetrics(MetricsArgs& a) {
  if (!(a.options.icp_threshold > 0))
    Fail("--icp-threshold ", a.options.icp_threshold, ": must be > 0");
  a.options.icp = !a.no_icp;
  const std::vector<eval::Point3> pred = ReadCloud(a.pred), gt = ReadCloud(a.gt);
  const eval::ReconstructionMetrics m = eval::EvaluateReconstruction(pred, gt, a.options);
  std::printf("pred %zu points, gt %zu points", m.pred_points, m.gt_points);
  if (a.options.icp) {
    std::printf(", ICP (threshold %g): fitness %.6f, inlier rmse %.6g", a.options.icp_threshold,
                m.icp_fitness, m.icp_inlier_rmse);
  }
  std::printf("\n");
  nlohmann::json j;
  const auto values = m.TableMetrics();
  for (size_t k = 0; k < values.size(); ++k) {
    const char* name = eval::ReconstructionMetrics::kTableMetricNames[k];
    std::printf("  %-9s %.6f\n", name, values[k]);
    j[name] = values[k];
  }
  if (!a.json.empty()) {
    j["icp_fitness"] = m.icp_fitness;
    j["icp_inlier_rmse"] = m.icp_inlier_rmse;
    j["icp_transformation"] = m.icp_transform;
    j["pred_points"] = m.pred_points;
    j["gt_points"] = m.gt_points;
    WriteFileAtomic(a.json, io::DumpJsonWithInfinity(j) + "\n");
  }
}

}  // namespace

void RegisterMetrics(CLI::App& app) {
  auto args = std::make_shared<MetricsArgs>();
  CLI::App* cmd = app.add_subcommand(
      "metrics",
      "Acc / Comp / NC of a point cloud against a ground truth (point-to-point ICP first, no "
      "normalisation)");
  cmd->add_option("--pred", args->pred, "predicted point cloud (.ply)")->required();
  cmd->add_option("--gt", args->gt, "ground-truth point cloud (.ply)")->required();
  cmd->add_option("--icp-threshold", args->options.icp_threshold,
                  "ICP max correspondence distance in the clouds' units (100 for DTU's mm)")
      ->capture_default_str();
  cmd->add_flag("--no-icp", args->no_icp, "score the clouds as they are");
  cmd->add_option("--json", args->json,
                  "write acc, acc_med, comp, comp_med, nc1, nc1_med, nc2, nc2_med, nc, nc_med "
                  "(and the ICP result) here");
  cmd->callback([args] { RunMetrics(*args); });
}

}  // namespace test3r::cli
