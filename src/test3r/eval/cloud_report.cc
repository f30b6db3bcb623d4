#include "test3r/eval/cloud_report.h"

#include <cstdio>

#include "test3r/io/ply.h"
#include "test3r/util/error.h"

namespace test3r::eval {

std::vector<Point3> ReadPointCloud(const std::string& path) {
  const io::PointCloud c = io::ReadPly(path);
  if (c.size() == 0) Fail(path, ": the point cloud is empty");
  std::vector<Point3> points(c.size());
  for (size_t i = 0; i < c.size(); ++i)
    points[i] = {c.xyz[3 * i], c.xyz[3 * i + 1], c.xyz[3 * i + 2]};
  return points;
}

std::string DescribeReconstruction(const ReconstructionMetrics& m, const ReconstructionOptions& o) {
  char line[256];
  std::snprintf(line, sizeof(line), "pred %zu points, gt %zu points", m.pred_points, m.gt_points);
  std::string text = line;
  if (o.icp) {
    std::snprintf(line, sizeof(line), ", ICP (threshold %g): fitness %.6f, inlier rmse %.6g",
                  o.icp_threshold, m.icp_fitness, m.icp_inlier_rmse);
    text += line;
  }
  text += "\n";
  const auto values = m.TableMetrics();
  for (size_t k = 0; k < values.size(); ++k) {
    std::snprintf(line, sizeof(line), "  %-9s %.6f\n", ReconstructionMetrics::kTableMetricNames[k],
                  values[k]);
    text += line;
  }
  return text;
}

nlohmann::json ReconstructionJson(const ReconstructionMetrics& m) {
  nlohmann::json j;
  const auto values = m.TableMetrics();
  for (size_t k = 0; k < values.size(); ++k)
    j[ReconstructionMetrics::kTableMetricNames[k]] = values[k];
  j["icp_fitness"] = m.icp_fitness;
  j["icp_inlier_rmse"] = m.icp_inlier_rmse;
  j["icp_transformation"] = m.icp_transform;
  j["pred_points"] = m.pred_points;
  j["gt_points"] = m.gt_points;
  return j;
}

}  // namespace test3r::eval
