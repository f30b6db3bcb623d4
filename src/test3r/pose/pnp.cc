#include "test3r/pose/pnp.h"

#include <torch/torch.h>

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <vector>

#include "test3r/util/error.h"

namespace test3r::pose {

std::optional<align::PnpResult> SolvePnpRansac(const align::PnpProblem& problem) {
  const at::Tensor pts = problem.pts3d.detach().to(torch::kCPU, torch::kFloat32).contiguous();
  const at::Tensor mask = problem.mask.to(torch::kCPU, torch::kBool).contiguous();
  if (pts.dim() != 3 || pts.size(2) != 3) Fail("PnP: points must be [H, W, 3], got ", pts.sizes());
  if (mask.dim() != 2 || mask.size(0) != pts.size(0) || mask.size(1) != pts.size(1))
    Fail("PnP: mask ", mask.sizes(), " does not match points ", pts.sizes());
  const int64_t h = pts.size(0), w = pts.size(1);
  const float* p = pts.data_ptr<float>();
  const bool* m = mask.data_ptr<bool>();
  std::vector<cv::Point3f> object;
  std::vector<cv::Point2f> image;
  for (int64_t r = 0; r < h; ++r) {
    for (int64_t c = 0; c < w; ++c) {
      const int64_t k = r * w + c;
      if (!m[k]) continue;
      object.emplace_back(p[3 * k], p[3 * k + 1], p[3 * k + 2]);
      image.emplace_back(static_cast<float>(c), static_cast<float>(r));
    }
  }
  if (object.size() < 4) return std::nullopt;

  std::vector<double> focals;
  if (problem.focal) {
    focals.push_back(*problem.focal);
  } else {
    const double s = static_cast<double>(std::max(h, w));
    const double lo = std::log(s / 2), hi = std::log(s * 3);
    for (int k = 0; k < 21; ++k) focals.push_back(std::exp(lo + (hi - lo) * k / 20.0));
    focals.front() = s / 2;
    focals.back() = s * 3;
  }

  int best_score = 0;
  cv::Mat best_rvec, best_tvec;
  double best_focal = 0;
  for (const double f : focals) {
    const cv::Mat k =
        (cv::Mat_<float>(3, 3) << static_cast<float>(f), 0.f, static_cast<float>(problem.cx), 0.f,
         static_cast<float>(f), static_cast<float>(problem.cy), 0.f, 0.f, 1.f);
    cv::Mat rvec, tvec;
    std::vector<int> inliers;
    bool ok = false;
    try {
      ok = cv::solvePnPRansac(object, image, k, cv::noArray(), rvec, tvec, false,
                              problem.iterations, static_cast<float>(problem.reprojection_error),
                              0.99, inliers, cv::SOLVEPNP_SQPNP);
    } catch (const cv::Exception&) {
      ok = false;
    }
    if (!ok) continue;
    const int score = static_cast<int>(inliers.size());
    if (score > best_score) {
      best_score = score;
      best_rvec = rvec.clone();
      best_tvec = tvec.clone();
      best_focal = f;
    }
  }
  if (best_score == 0) return std::nullopt;

  cv::Mat rot;
  cv::Rodrigues(best_rvec, rot);  // world to camera
  rot.convertTo(rot, CV_64F);
  cv::Mat tvec;
  best_tvec.convertTo(tvec, CV_64F);
  at::Tensor w2c = torch::eye(4, torch::kFloat32);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) w2c[r][c] = static_cast<float>(rot.at<double>(r, c));
    w2c[r][3] = static_cast<float>(tvec.at<double>(r));
  }
  align::PnpResult res;
  res.focal = best_focal;
  res.cam_to_world = torch::linalg_inv(w2c);
  return res;
}

align::PnpSolver OpenCvPnpSolver() { return &SolvePnpRansac; }

}  // namespace test3r::pose
