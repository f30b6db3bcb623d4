#include "test3r/eval/metrics.h"

#include <open3d/geometry/KDTreeFlann.h>
#include <open3d/geometry/KDTreeSearchParam.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/pipelines/registration/Registration.h>
#include <open3d/pipelines/registration/TransformationEstimation.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <thread>

#include "test3r/util/error.h"

namespace test3r::eval {

const std::array<const char*, ReconstructionMetrics::kNumTableMetrics>
    ReconstructionMetrics::kTableMetricNames = {
        "acc", "acc_med", "comp", "comp_med", "nc1", "nc1_med", "nc2", "nc2_med", "nc", "nc_med"};

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Runs fn(begin, end) over [0, n) in contiguous chunks on all cores.
template <typename Fn>
void ParallelFor(size_t n, const Fn& fn) {
  const size_t threads =
      std::min<size_t>(std::max(1u, std::thread::hardware_concurrency()), (n + 4095) / 4096);
  if (threads <= 1) {
    fn(size_t{0}, n);
    return;
  }
  std::vector<std::thread> pool;
  const size_t chunk = (n + threads - 1) / threads;
  for (size_t t = 0; t < threads; ++t) {
    const size_t begin = t * chunk, end = std::min(n, begin + chunk);
    if (begin < end) pool.emplace_back([&fn, begin, end] { fn(begin, end); });
  }
  for (std::thread& th : pool) th.join();
}

double Mean(const std::vector<double>& v) {
  if (v.empty()) return kNaN;
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

std::shared_ptr<open3d::geometry::PointCloud> ToOpen3d(const std::vector<Point3>& points) {
  auto cloud = std::make_shared<open3d::geometry::PointCloud>();
  cloud->points_.resize(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    cloud->points_[i] = Eigen::Vector3d(points[i][0], points[i][1], points[i][2]);
  }
  return cloud;
}

std::vector<Point3> FromEigen(const std::vector<Eigen::Vector3d>& v) {
  std::vector<Point3> out(v.size());
  for (size_t i = 0; i < v.size(); ++i) out[i] = {v[i].x(), v[i].y(), v[i].z()};
  return out;
}

// For every query point: the distance to its nearest neighbour in `tree` and |<n_query, n_nn>|
// (scipy cKDTree.query, as Test3R's accuracy() / completion()).
void NearestNeighbours(const open3d::geometry::PointCloud& query,
                       const open3d::geometry::PointCloud& reference,
                       const open3d::geometry::KDTreeFlann& tree, std::vector<double>* distances,
                       std::vector<double>* normal_dots) {
  const size_t n = query.points_.size();
  distances->assign(n, 0.0);
  normal_dots->assign(n, 0.0);
  std::atomic<bool> failed{false};
  ParallelFor(n, [&](size_t begin, size_t end) {
    std::vector<int> index(1);
    std::vector<double> dist2(1);
    for (size_t i = begin; i < end; ++i) {
      if (tree.SearchKNN(query.points_[i], 1, index, dist2) < 1) {
        failed = true;  // no throwing on a worker thread
        return;
      }
      (*distances)[i] = std::sqrt(dist2[0]);
      (*normal_dots)[i] = std::abs(query.normals_[i].dot(reference.normals_[index[0]]));
    }
  });
  if (failed) Fail("nearest-neighbour search failed");
}

void RequireFinite(const std::vector<Point3>& points, const char* what) {
  size_t bad = 0;
  for (const Point3& p : points) {
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) ++bad;
  }
  if (bad > 0) Fail(bad, " of ", points.size(), " ", what, " points are not finite");
}

}  // namespace

Pose IdentityPose() { return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}; }

Point3 Transform(const Pose& m, const Point3& p) {
  return {m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3],
          m[4] * p[0] + m[5] * p[1] + m[6] * p[2] + m[7],
          m[8] * p[0] + m[9] * p[1] + m[10] * p[2] + m[11]};
}

Pose InversePose(const Pose& m) {
  Pose r = IdentityPose();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r[4 * i + j] = m[4 * j + i];  // R^T
  }
  for (int i = 0; i < 3; ++i) {
    r[4 * i + 3] = -(r[4 * i] * m[3] + r[4 * i + 1] * m[7] + r[4 * i + 2] * m[11]);
  }
  return r;
}

double Median(std::vector<double> v) {
  if (v.empty()) return kNaN;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  if (v.size() % 2 == 1) return v[mid];
  const double upper = v[mid];
  const double lower = *std::max_element(v.begin(), v.begin() + mid);
  return 0.5 * (lower + upper);
}

double LowerMedian(std::vector<double> v) {
  if (v.empty()) return kNaN;
  const size_t mid = (v.size() - 1) / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

NormalizedClouds NormalizeScaleShift(const std::vector<float>& pred_cam1,
                                     const std::vector<float>& gt_cam1,
                                     const std::vector<uint8_t>& valid, const Pose& gt_first_pose) {
  const size_t n = valid.size();
  if (pred_cam1.size() != 3 * n || gt_cam1.size() != 3 * n) {
    Fail("NormalizeScaleShift: ", pred_cam1.size(), " predicted and ", gt_cam1.size(),
         " ground-truth coordinates for ", n, " pixels");
  }
  NormalizedClouds out;
  for (size_t i = 0; i < n; ++i) {
    if (!valid[i]) continue;
    out.pred.push_back({pred_cam1[3 * i], pred_cam1[3 * i + 1], pred_cam1[3 * i + 2]});
    out.gt.push_back({gt_cam1[3 * i], gt_cam1[3 * i + 1], gt_cam1[3 * i + 2]});
  }
  if (out.gt.empty()) Fail("no valid ground-truth pixel to evaluate");

  auto shift_z = [](std::vector<Point3>* pts) {
    std::vector<double> z(pts->size());
    for (size_t i = 0; i < pts->size(); ++i) z[i] = (*pts)[i][2];
    const double shift = LowerMedian(std::move(z));
    for (Point3& p : *pts) p[2] -= shift;
    return shift;
  };
  auto median_scale = [](const std::vector<Point3>& pts) {
    Point3 centre;
    std::vector<double> coord(pts.size());
    for (int c = 0; c < 3; ++c) {
      for (size_t i = 0; i < pts.size(); ++i) coord[i] = pts[i][c];
      centre[c] = LowerMedian(coord);
    }
    std::vector<double> dist(pts.size());
    for (size_t i = 0; i < pts.size(); ++i) {
      const double dx = pts[i][0] - centre[0], dy = pts[i][1] - centre[1],
                   dz = pts[i][2] - centre[2];
      dist[i] = std::sqrt(dx * dx + dy * dy + dz * dz);
    }
    return LowerMedian(std::move(dist));
  };

  out.gt_shift_z = shift_z(&out.gt);
  out.pred_shift_z = shift_z(&out.pred);
  out.gt_scale = median_scale(out.gt);
  out.pred_scale = std::clamp(median_scale(out.pred), 1e-3, 1e3);
  const double factor = out.gt_scale / out.pred_scale;
  for (Point3& p : out.pred) {
    for (double& v : p) v *= factor;
  }
  for (auto* cloud : {&out.pred, &out.gt}) {
    for (Point3& p : *cloud) {
      p[2] += out.gt_shift_z;  // the GT shift for both, as launch.py
      p = Transform(gt_first_pose, p);
    }
  }
  return out;
}

ReconstructionMetrics EvaluateReconstruction(const std::vector<Point3>& pred,
                                             const std::vector<Point3>& gt,
                                             const ReconstructionOptions& options,
                                             ReconstructionDetail* detail) {
  namespace reg = open3d::pipelines::registration;
  if (pred.empty() || gt.empty()) {
    Fail("cannot evaluate a reconstruction with ", pred.size(), " predicted and ", gt.size(),
         " ground-truth points");
  }
  RequireFinite(pred, "predicted");
  RequireFinite(gt, "ground-truth");
  auto source = ToOpen3d(pred);
  auto target = ToOpen3d(gt);
  ReconstructionMetrics m;
  m.pred_points = pred.size();
  m.gt_points = gt.size();
  if (options.icp) {
    const reg::RegistrationResult icp = reg::RegistrationICP(
        *source, *target, options.icp_threshold, Eigen::Matrix4d::Identity(),
        reg::TransformationEstimationPointToPoint(false),
        reg::ICPConvergenceCriteria(options.icp_relative_fitness, options.icp_relative_rmse,
                                    options.icp_max_iteration));
    source->Transform(icp.transformation_);
    m.icp_fitness = icp.fitness_;
    m.icp_inlier_rmse = icp.inlier_rmse_;
    for (int i = 0; i < 4; ++i) {
      for (int j = 0; j < 4; ++j) m.icp_transform[4 * i + j] = icp.transformation_(i, j);
    }
  }
  const open3d::geometry::KDTreeSearchParamKNN knn(options.normal_knn);
  source->EstimateNormals(knn, /*fast_normal_computation=*/true);
  target->EstimateNormals(knn, /*fast_normal_computation=*/true);

  const open3d::geometry::KDTreeFlann gt_tree(*target), pred_tree(*source);
  std::vector<double> dist, dots;
  NearestNeighbours(*source, *target, gt_tree, &dist, &dots);
  m.acc = Mean(dist);
  m.acc_med = Median(dist);
  m.nc1 = Mean(dots);
  m.nc1_med = Median(dots);
  NearestNeighbours(*target, *source, pred_tree, &dist, &dots);
  m.comp = Mean(dist);
  m.comp_med = Median(dist);
  m.nc2 = Mean(dots);
  m.nc2_med = Median(dots);
  m.nc = 0.5 * (m.nc1 + m.nc2);
  m.nc_med = 0.5 * (m.nc1_med + m.nc2_med);
  if (detail != nullptr) {
    detail->pred_after_icp = FromEigen(source->points_);
    detail->pred_normals = FromEigen(source->normals_);
    detail->gt_normals = FromEigen(target->normals_);
  }
  return m;
}

namespace {

struct AlignedDepthErrors {
  double absrel = 0;                  // a fraction
  std::vector<double> inlier_shares;  // per threshold, fractions
  double scale = 1;
  size_t pixels = 0;
};

// EvaluateDepth's core, shared with EvaluateViewDepth: the evaluated pixels, the optional median
// alignment, clipping, AbsRel and the share of inliers below each threshold.
AlignedDepthErrors AlignAndCompareDepth(const std::vector<float>& pred,
                                        const std::vector<float>& gt,
                                        const std::vector<uint8_t>& evaluated,
                                        bool median_alignment, double clip_min, double clip_max,
                                        const std::vector<double>& thresholds) {
  const size_t n = gt.size();
  if (pred.size() != n || (!evaluated.empty() && evaluated.size() != n)) {
    Fail("depth evaluation: ", pred.size(), " predicted depths, ", n, " ground-truth depths, ",
         evaluated.size(), " mask values");
  }
  std::vector<size_t> pixels;
  for (size_t i = 0; i < n; ++i) {
    if (gt[i] > 0 && std::isfinite(gt[i]) && (evaluated.empty() || evaluated[i])) {
      pixels.push_back(i);
    }
  }
  AlignedDepthErrors e;
  e.pixels = pixels.size();
  if (pixels.empty()) {
    e.absrel = e.scale = kNaN;
    e.inlier_shares.assign(thresholds.size(), kNaN);
    return e;
  }
  double scale = 1;
  if (median_alignment) {
    std::vector<double> g, p;
    for (size_t i : pixels) {
      g.push_back(gt[i]);
      p.push_back(pred[i]);
    }
    scale = Median(std::move(g)) / Median(std::move(p));
    if (!std::isfinite(scale)) scale = kNaN;  // RobustMVD then leaves the prediction unscaled
  }
  e.scale = scale;
  double rel_sum = 0;
  std::vector<double> inliers(thresholds.size(), 0);
  for (size_t i : pixels) {
    double d = pred[i];
    if (std::isfinite(scale)) d *= scale;
    if (!std::isnan(d)) d = std::clamp(d, clip_min, clip_max);
    const double g = gt[i];
    // RobustMVD's nan_to_num conventions: a non-finite error counts 0, a non-finite ratio as an
    // outlier.
    const double rel = std::abs(d - g) / g;
    if (std::isfinite(rel)) rel_sum += rel;
    double r1 = g / d, r2 = d / g;
    if (!std::isfinite(r1)) r1 = std::numeric_limits<double>::max();
    if (!std::isfinite(r2)) r2 = 0;
    const double max_rel = std::max(r1, r2);
    for (size_t t = 0; t < thresholds.size(); ++t) {
      if (max_rel > 0 && max_rel < thresholds[t]) inliers[t] += 1;
    }
  }
  const double count = static_cast<double>(pixels.size());
  e.absrel = rel_sum / count;
  for (double& v : inliers) v /= count;
  e.inlier_shares = std::move(inliers);
  return e;
}

}  // namespace

DepthMetrics EvaluateDepth(const std::vector<float>& pred, const std::vector<float>& gt,
                           const std::vector<uint8_t>& evaluated, const DepthOptions& options) {
  const AlignedDepthErrors e =
      AlignAndCompareDepth(pred, gt, evaluated, options.median_alignment, options.clip_min,
                           options.clip_max, {options.inlier_threshold});
  DepthMetrics m;
  m.absrel = 100.0 * e.absrel;
  m.inlier_ratio = 100.0 * e.inlier_shares[0];
  m.scale = e.scale;
  m.pixels = e.pixels;
  return m;
}

const std::array<const char*, ViewDepthMetrics::kNumMetrics> ViewDepthMetrics::kNames = {
    "depth_abs_rel", "depth_delta_1_25", "depth_tau_1_03"};

ViewDepthMetrics EvaluateViewDepth(const std::vector<float>& pred, const std::vector<float>& gt) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const AlignedDepthErrors e =
      AlignAndCompareDepth(pred, gt, {}, /*median_alignment=*/true, -kInf, kInf, {1.25, 1.03});
  ViewDepthMetrics m;
  m.abs_rel = e.absrel;
  m.delta_1_25 = e.inlier_shares[0];
  m.tau_1_03 = e.inlier_shares[1];
  m.pixels = e.pixels;
  return m;
}

ViewDepthMetrics MeanViewDepth(const std::vector<ViewDepthMetrics>& views) {
  ViewDepthMetrics mean;
  std::array<double*, ViewDepthMetrics::kNumMetrics> sums = {&mean.abs_rel, &mean.delta_1_25,
                                                             &mean.tau_1_03};
  std::array<int, ViewDepthMetrics::kNumMetrics> counts = {};
  for (const ViewDepthMetrics& v : views) {
    const auto values = v.Values();
    for (size_t k = 0; k < values.size(); ++k) {
      if (std::isfinite(values[k])) *sums[k] += values[k], ++counts[k];
    }
    mean.pixels += v.pixels;
  }
  for (size_t k = 0; k < sums.size(); ++k) *sums[k] = counts[k] > 0 ? *sums[k] / counts[k] : kNaN;
  return mean;
}

}  // namespace test3r::eval
