#include "test3r/align/clean_pointcloud.h"

#include <torch/torch.h>

#include "test3r/align/geometry.h"
#include "test3r/util/error.h"

namespace test3r::align {

void CleanPointcloud(Scene& scene, double min_conf_thr, double tol, double bad_conf) {
  const size_t n = scene.conf.size();
  if (scene.pts3d.size() != n || scene.depthmaps.size() != n ||
      scene.poses_c2w.size(0) != static_cast<int64_t>(n) ||
      scene.focals.size(0) != static_cast<int64_t>(n))
    Fail("clean point cloud: inconsistent scene (", n, " confidence maps)");
  if (!(tol >= 0 && tol < 1)) Fail("clean point cloud: tol must be in [0, 1), got ", tol);
  torch::NoGradGuard no_grad;
  const at::Tensor cams = InvertPose(scene.poses_c2w);  // world to camera
  std::vector<at::Tensor> res;
  for (const at::Tensor& c : scene.conf) res.push_back(c.clone());
  for (size_t i = 0; i < n; ++i) {
    const at::Tensor& pts = scene.pts3d[i];
    for (size_t j = 0; j < n; ++j) {
      if (i == j) continue;
      const at::Tensor proj = Geotrf(cams[j].to(pts.options()), pts);  // [H_i, W_i, 3]
      const at::Tensor depth = proj.select(-1, 2);
      const double f = scene.focals[j].item<double>();
      const double cx = scene.principal_points[j][0].item<double>();
      const double cy = scene.principal_points[j][1].item<double>();
      // K @ p, then divided by z (upstream geotrf(K, proj, norm=1)), rounded half to even.
      const at::Tensor x = proj.select(-1, 0), y = proj.select(-1, 1);
      const at::Tensor u = ((f * x + cx * depth) / depth).round().to(torch::kLong);
      const at::Tensor v = ((f * y + cy * depth) / depth).round().to(torch::kLong);
      const int64_t h = res[j].size(0), w = res[j].size(1);
      const at::Tensor inside = (depth > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h);
      const at::Tensor flat_j = (v * w + u).masked_select(inside);
      const at::Tensor depth_j = scene.depthmaps[j].reshape({-1}).index_select(0, flat_j);
      const at::Tensor conf_j = res[j].reshape({-1}).index_select(0, flat_j);
      const at::Tensor bad = (depth.masked_select(inside) < (1 - tol) * depth_j) &
                             (res[i].masked_select(inside) < conf_j);
      at::Tensor bad_i = torch::zeros_like(inside);
      bad_i.masked_scatter_(inside, bad);
      res[i] = torch::where(bad_i, res[i].clamp_max(bad_conf), res[i]);
    }
  }
  scene.conf = res;
  scene.masks.clear();
  for (const at::Tensor& c : scene.conf) scene.masks.push_back(c > min_conf_thr);
}

}  // namespace test3r::align
