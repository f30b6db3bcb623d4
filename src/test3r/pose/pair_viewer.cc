#include "test3r/pose/pair_viewer.h"

#include <torch/torch.h>

#include <cmath>

#include "test3r/align/geometry.h"
#include "test3r/pose/pnp.h"
#include "test3r/util/error.h"

namespace test3r::pose {

PairViewerResult PairViewer(const align::PairPredictions& pairs, const PairViewerOptions& options) {
  if (pairs.edges.size() != 2 || pairs.pts3d_i.size() != 2 || pairs.pts3d_j.size() != 2 ||
      pairs.conf_i.size() != 2 || pairs.conf_j.size() != 2)
    Fail("pair viewer: expected exactly 2 edges with predictions, got ", pairs.edges.size());
  int e01 = -1, e10 = -1;
  for (int e = 0; e < 2; ++e) {
    if (pairs.edges[e] == align::Edge{0, 1}) e01 = e;
    if (pairs.edges[e] == align::Edge{1, 0}) e10 = e;
  }
  if (e01 < 0 || e10 < 0) Fail("pair viewer: the edges must be (0, 1) and (1, 0)");
  const auto fopt = pairs.pts3d_i[0].options().dtype(torch::kFloat32);
  auto f32 = [&](const at::Tensor& t) { return t.detach().to(fopt); };
  // edge_of[i] = edge (i, 1 - i)
  const int edge_of[2] = {e01, e10};
  torch::NoGradGuard no_grad;

  std::array<at::Tensor, 2> im_conf;
  for (int i = 0; i < 2; ++i) {
    const int own = edge_of[i], other = edge_of[1 - i];
    const at::Tensor ci = f32(pairs.conf_i[own]), cj = f32(pairs.conf_j[other]);
    if (!ci.sizes().equals(cj.sizes())) Fail("pair viewer: incorrect shape for image ", i);
    im_conf[i] = torch::maximum(torch::zeros_like(ci), torch::maximum(ci, cj));
  }

  PairViewerResult out;
  std::array<double, 2> focals{};
  std::array<at::Tensor, 2> rel_poses;  // camera i -> camera (1 - i)
  at::Tensor pp = torch::zeros({2, 2}, torch::kFloat32);
  for (int i = 0; i < 2; ++i) {
    const int e = edge_of[i];
    out.edge_scores[i] = (f32(pairs.conf_i[e]).mean() * f32(pairs.conf_j[e]).mean()).item<double>();
    const at::Tensor pts_own = f32(pairs.pts3d_i[e]);
    const int64_t h = pts_own.size(0), w = pts_own.size(1);
    const at::Tensor ppi = torch::tensor({w / 2.0, h / 2.0}, fopt);
    pp[i] = ppi.cpu();
    focals[i] = align::EstimateFocalWeiszfeld(pts_own.unsqueeze(0), ppi).item<double>();

    align::PnpProblem problem;
    problem.pts3d = f32(pairs.pts3d_j[edge_of[1 - i]]).cpu();  // view i in camera (1 - i)
    if (problem.pts3d.size(0) != h || problem.pts3d.size(1) != w)
      Fail("pair viewer: incorrect shape for image ", i);
    problem.mask = (im_conf[i] > options.min_conf_thr).cpu();
    problem.focal = focals[i];
    problem.cx = w / 2.0;
    problem.cy = h / 2.0;
    problem.iterations = options.pnp_iterations;
    problem.reprojection_error = options.reprojection_error;
    const auto res = SolvePnpRansac(problem);
    rel_poses[i] = res ? res->cam_to_world.to(fopt) : torch::eye(4, fopt);
  }

  at::Tensor poses;
  std::array<at::Tensor, 2> depth;
  if (out.edge_scores[0] > out.edge_scores[1]) {  // point cloud in camera 0
    poses = torch::stack({torch::eye(4, fopt), rel_poses[1]});
    depth[0] = f32(pairs.pts3d_i[e01]).select(-1, 2);
    depth[1] =
        align::Geotrf(align::InvertPose(rel_poses[1]), f32(pairs.pts3d_j[e01])).select(-1, 2);
  } else {  // point cloud in camera 1
    poses = torch::stack({rel_poses[0], torch::eye(4, fopt)});
    depth[0] =
        align::Geotrf(align::InvertPose(rel_poses[0]), f32(pairs.pts3d_j[e10])).select(-1, 2);
    depth[1] = f32(pairs.pts3d_i[e10]).select(-1, 2);
  }

  align::Scene& scene = out.scene;
  scene.poses_c2w = poses;
  scene.focals = torch::tensor({focals[0], focals[1]}, torch::kFloat64).to(fopt);
  scene.principal_points = pp.to(fopt);
  for (int i = 0; i < 2; ++i) {
    scene.depthmaps.push_back(depth[i].contiguous());
    scene.pts3d.push_back(align::DepthmapToPts3d(depth[i], static_cast<float>(focals[i]),
                                                 pp[i][0].item<double>(), pp[i][1].item<double>(),
                                                 poses[i]));
    scene.conf.push_back(im_conf[i]);
    scene.masks.push_back(im_conf[i] > options.min_conf_thr);
  }
  // Nothing is optimised: no loss to report, and 0 rather than upstream's NaN (PairViewer's
  // forward returns float('nan')), which scene.npz, cameras.json and run.json would carry.
  scene.final_loss = 0;
  return out;
}

}  // namespace test3r::pose
