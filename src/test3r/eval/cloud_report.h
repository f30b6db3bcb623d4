#pragma once

// Scoring two point-cloud files as `test3r metrics` does: reading them, the one-screen report and
// the JSON record.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "test3r/eval/metrics.h"

namespace test3r::eval {

// The points of a PLY file; an Error naming the file when it has none.
std::vector<Point3> ReadPointCloud(const std::string& path);

// "pred N points, gt M points[, ICP ...]" and the ten table metrics, one per line.
std::string DescribeReconstruction(const ReconstructionMetrics& metrics,
                                   const ReconstructionOptions& options);

// The ten table metrics by name, the ICP result and the point counts.
nlohmann::json ReconstructionJson(const ReconstructionMetrics& metrics);

}  // namespace test3r::eval
