// Initialisations of the global alignment (dust3r/cloud_opt/init_im_poses.py).

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <deque>
#include <numeric>
#include <set>
#include <tuple>

#include "test3r/align/aligner_impl.h"
#include "test3r/align/geometry.h"
#include "test3r/align/global_aligner.h"
#include "test3r/util/error.h"

namespace test3r::align {
namespace {

// A scored edge as upstream's MST keeps it: (score, i, j).
struct ScoredEdge {
  double score;
  int i, j;
  bool operator<(const ScoredEdge& o) const {
    return std::tie(score, i, j) < std::tie(o.score, o.i, o.j);
  }
};

// scipy.sparse.csgraph.minimum_spanning_tree on the graph of -scores (Kruskal: entries by
// increasing weight, ties in row-major order; an entry joining two components is kept with its
// direction). Duplicated (i, j) entries keep the last score, as upstream's dict does.
std::vector<ScoredEdge> SpanningTree(int n, const std::vector<Edge>& edges,
                                     const std::vector<double>& scores) {
  std::map<Edge, double> graph;
  for (size_t e = 0; e < edges.size(); ++e) graph[edges[e]] = scores[e];
  std::vector<ScoredEdge> entries;
  for (const auto& [edge, score] : graph)  // row-major, as the CSR matrix
    if (score != 0) entries.push_back({score, edge.first, edge.second});
  std::stable_sort(entries.begin(), entries.end(),
                   [](const ScoredEdge& a, const ScoredEdge& b) { return -a.score < -b.score; });
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  auto root = [&](int v) {
    while (parent[v] != v) v = parent[v] = parent[parent[v]];
    return v;
  };
  std::vector<ScoredEdge> tree;
  for (const ScoredEdge& s : entries) {
    const int a = root(s.i), b = root(s.j);
    if (a == b) continue;
    parent[b] = a;
    tree.push_back(s);
  }
  return tree;
}

at::Tensor Eye4(const at::TensorOptions& opt) { return torch::eye(4, opt); }

// init_im_poses.align_multiple_poses: similarity taking the camera centres (and points a little
// along each optical axis) of src onto those of dst.
Similarity AlignMultiplePoses(const at::Tensor& src, const at::Tensor& dst) {
  auto center_and_z = [](const at::Tensor& poses) {
    const at::Tensor p = poses.to(torch::kCPU, torch::kFloat64);
    const at::Tensor centres = p.narrow(1, 0, 3).select(2, 3);  // [N, 3]
    std::vector<double> dists;
    for (int64_t a = 0; a < centres.size(0); ++a)
      for (int64_t b = a + 1; b < centres.size(0); ++b)
        dists.push_back((centres[a] - centres[b]).norm().item<double>());
    double med = 0;
    if (!dists.empty()) {
      std::sort(dists.begin(), dists.end());
      const size_t k = dists.size() / 2;
      med = dists.size() % 2 ? dists[k] : (dists[k - 1] + dists[k]) / 2;  // numpy median
    }
    const double eps = med / 100;
    return torch::cat({centres, centres + eps * p.narrow(1, 0, 3).select(2, 2)});
  };
  return RigidPointsRegistration(center_and_z(src), center_and_z(dst), at::Tensor(), true);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Setters (no grad)

void GlobalAligner::Impl::SetPwPose(int e, const Similarity& sim) {
  torch::NoGradGuard no_grad;
  const at::Tensor raw = PoseToRaw(sim.rotation, sim.translation, sim.scale);
  pw_poses[e].narrow(0, 0, 7).copy_(raw.to(fopt));
  pw_poses[e][7] = static_cast<float>(std::log(sim.scale));
}

void GlobalAligner::Impl::SetImPose(int i, const at::Tensor& cam_to_world) {
  if (poses_known) return;
  torch::NoGradGuard no_grad;
  const at::Tensor p = cam_to_world.detach().to(torch::kCPU, torch::kFloat32);
  const at::Tensor raw =
      PoseToRaw(p.narrow(0, 0, 3).narrow(1, 0, 3), p.narrow(0, 0, 3).select(1, 3));
  im_poses[i].copy_(raw.to(fopt));
}

void GlobalAligner::Impl::SetDepthmap(int i, const at::Tensor& depth) {
  torch::NoGradGuard no_grad;
  at::Tensor flat = depth.detach().to(fopt).reshape({-1});
  if (flat.size(0) < max_area)
    flat = torch::cat({flat, torch::zeros({max_area - flat.size(0)}, fopt)});
  // log(depth).nan_to_num(neginf=0): NaN (negative depth) and -inf (zero depth) become 0.
  im_depthmaps[i].copy_(flat.log().nan_to_num(0.0, c10::nullopt, 0.0));
}

void GlobalAligner::Impl::SetFocal(int i, double focal) {
  if (focals_known) return;
  if (!(focal > 0) || !std::isfinite(focal)) {
    // The estimate is clipped at 0 (as upstream) when the pointmap is mirrored or behind the
    // camera; log(0) would make every parameter NaN (upstream does just that). Start from
    // upstream's focal_base, a 60 degree field of view, instead.
    const auto [h, w] = shapes[i];
    focal = std::max(h, w) / (2.0 * std::tan(M_PI / 6.0));
  }
  torch::NoGradGuard no_grad;
  im_focals[i][0] = static_cast<float>(opt.focal_break * std::log(focal));
}

int GlobalAligner::Impl::BestOwnEdge(int view) const {
  int best = -1;
  for (int e = 0; e < num_edges; ++e)
    if (edges[e].first == view && (best < 0 || edge_scores[e] > edge_scores[best])) best = e;
  return best;
}

std::optional<PnpResult> GlobalAligner::Impl::SolvePnp(const at::Tensor& pts3d,
                                                       const at::Tensor& mask,
                                                       std::optional<double> focal, double cx,
                                                       double cy, const at::Tensor& own_pts,
                                                       const at::Tensor& own_conf) const {
  if (!opt.pnp) {
    Fail(
        "global alignment: a view needs PnP but no solver is set (GlobalAlignOptions.pnp: "
        "pose::OpenCvPnpSolver() as upstream, or align::RegistrationPnpSolver())");
  }
  const at::Tensor m = mask.to(torch::kCPU, torch::kBool);
  if (m.sum().item<int64_t>() < 4) return std::nullopt;  // PnP needs at least 4 points
  PnpProblem problem;
  problem.pts3d = pts3d.detach().to(torch::kCPU, torch::kFloat32).contiguous();
  problem.mask = m.contiguous();
  problem.focal = focal;
  problem.cx = cx;
  problem.cy = cy;
  problem.iterations = opt.niter_pnp;
  problem.own_pts3d = own_pts;
  problem.own_conf = own_conf;
  return opt.pnp(problem);
}

PnpSolver RegistrationPnpSolver() {
  return [](const PnpProblem& p) -> std::optional<PnpResult> {
    if (!p.own_pts3d.defined()) return std::nullopt;
    const at::Tensor w = p.own_conf * p.mask.to(p.own_conf.device()).to(p.own_conf.scalar_type());
    const Similarity sim =
        RigidPointsRegistration(p.own_pts3d, p.pts3d.to(p.own_pts3d.device()), w, true);
    PnpResult res;
    res.focal = p.focal.value_or(EstimateFocal(p.own_pts3d));
    res.cam_to_world = sim.Matrix(/*with_scale=*/false);
    return res;
  };
}

// ---------------------------------------------------------------------------------------------
// Minimum spanning tree (init_minimum_spanning_tree)

MstResult GlobalAligner::InitMst() {
  Impl& m = *impl_;
  torch::NoGradGuard no_grad;
  const int n = m.n;
  const std::vector<ScoredEdge> tree = SpanningTree(n, m.edges, m.edge_scores);
  std::map<Edge, int> edge_index;  // (i, j) -> index into the inputs (last one wins, as a dict)
  for (int e = 0; e < m.num_edges; ++e) edge_index[m.edges[e]] = e;

  std::vector<ScoredEdge> todo_sorted = tree;
  std::sort(todo_sorted.begin(), todo_sorted.end());
  std::deque<ScoredEdge> todo(todo_sorted.begin(), todo_sorted.end());

  MstResult res;
  res.pts3d.assign(n, at::Tensor());
  std::vector<at::Tensor> poses(n);
  std::vector<std::optional<double>> focals(n);
  res.posed_by_pnp.assign(n, false);

  for (int i = 0; i < n && i < static_cast<int>(m.focal_priors.size()); ++i)
    if (m.focal_priors[i] > 0) focals[i] = m.focal_priors[i];

  ScoredEdge first = todo.back();
  todo.pop_back();
  int cur = edge_index.at({first.i, first.j});  // upstream's i_j, kept across iterations
  res.pts3d[first.i] = m.PredI(cur).clone();
  res.pts3d[first.j] = m.PredJ(cur).clone();
  std::set<int> done = {first.i, first.j};
  poses[first.i] = Eye4(m.fopt);
  if (!focals[first.i]) focals[first.i] = EstimateFocal(m.PredI(cur));
  res.edges.push_back({first.i, first.j});

  size_t stalled = 0;  // consecutive re-queued edges (a disconnected tree would loop forever)
  while (!todo.empty()) {
    const ScoredEdge s = todo.back();
    todo.pop_back();
    const int i = s.i, j = s.j;
    // Upstream quirk (replicated): the focal of i comes from pred_i of the PREVIOUS edge.
    if (!focals[i]) focals[i] = EstimateFocal(m.PredI(cur));
    if (done.count(i)) {
      if (done.count(j)) Fail("minimum spanning tree: edge (", i, ", ", j, ") closes a loop");
      cur = edge_index.at({i, j});
      const Similarity sim = RigidPointsRegistration(m.PredI(cur), res.pts3d[i], m.ConfI(cur));
      res.pts3d[j] = Geotrf(sim.Matrix().to(m.fopt), m.PredJ(cur));
      done.insert(j);
      res.edges.push_back({i, j});
      if (!poses[i].defined()) poses[i] = sim.Matrix(false).to(m.fopt);
      stalled = 0;
    } else if (done.count(j)) {
      cur = edge_index.at({i, j});
      const Similarity sim = RigidPointsRegistration(m.PredJ(cur), res.pts3d[j], m.ConfJ(cur));
      res.pts3d[i] = Geotrf(sim.Matrix().to(m.fopt), m.PredI(cur));
      done.insert(i);
      res.edges.push_back({i, j});
      if (!poses[i].defined()) poses[i] = sim.Matrix(false).to(m.fopt);
      stalled = 0;
    } else {
      todo.push_front(s);  // try again later
      if (++stalled > todo.size()) Fail("global alignment: the pair graph is not connected");
    }
  }
  if (static_cast<int>(done.size()) != n)
    Fail("global alignment: the pair graph is not connected (", done.size(), " of ", n,
         " images reached)");

  // Complete the missing focals from the best edge of each image, then the missing poses by PnP.
  std::vector<int> order(m.num_edges);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return m.edge_scores[a] > m.edge_scores[b]; });
  for (int e : order) {
    const int i = m.edges[e].first;
    if (!focals[i]) focals[i] = EstimateFocal(m.PredI(e));
  }
  for (int i = 0; i < n; ++i) {
    if (!poses[i].defined()) {
      const at::Tensor mask = m.im_conf[i] > m.opt.min_conf_thr;
      const int own = m.BestOwnEdge(i);
      const auto [h, w] = m.shapes[i];
      const auto pnp = m.SolvePnp(res.pts3d[i], mask, focals[i], w / 2.0, h / 2.0,
                                  own >= 0 ? m.PredI(own) : at::Tensor(),
                                  own >= 0 ? m.ConfI(own) : at::Tensor());
      if (pnp) {
        focals[i] = pnp->focal;
        poses[i] = pnp->cam_to_world.to(m.fopt);
        res.posed_by_pnp[i] = true;
      }
    }
    if (!poses[i].defined()) poses[i] = Eye4(m.fopt);
  }
  at::Tensor im_poses = torch::stack(poses);
  for (int i = 0; i < n; ++i) res.focals.push_back(focals[i].value_or(0.0));
  res.poses = im_poses.clone();

  // init_from_pts3d.
  std::vector<at::Tensor> pts3d = res.pts3d;
  for (at::Tensor& p : pts3d) p = p.clone();
  if (m.poses_known) {
    const at::Tensor known = RawToPoses(m.im_poses);
    const Similarity sim = AlignMultiplePoses(im_poses, known);
    const at::Tensor trf = sim.Matrix().to(m.fopt);
    im_poses = torch::matmul(trf, im_poses);
    im_poses.narrow(1, 0, 3).narrow(2, 0, 3).div_(sim.scale);
    for (at::Tensor& p : pts3d) p = Geotrf(trf, p);
  }
  for (int e = 0; e < m.num_edges; ++e) {
    const int i = m.edges[e].first;
    m.SetPwPose(e, RigidPointsRegistration(m.PredI(e), pts3d[i], m.ConfI(e)));
  }
  if (m.norm_pw_scale) {
    const at::Tensor factor = (-m.pw_poses.select(1, 7).mean() + std::log(m.opt.base_scale)).exp();
    im_poses.narrow(1, 0, 3).select(2, 3).mul_(factor);
    for (at::Tensor& p : pts3d) p.mul_(factor);
  }
  for (int i = 0; i < n; ++i) {
    const at::Tensor cam2world = im_poses[i];
    const at::Tensor depth = Geotrf(InvertPose(cam2world), pts3d[i]).select(-1, 2);
    m.SetDepthmap(i, depth);
    m.SetImPose(i, cam2world);
    if (focals[i]) m.SetFocal(i, *focals[i]);
  }
  return res;
}

// ---------------------------------------------------------------------------------------------
// Known poses (init_from_known_poses)

void GlobalAligner::InitKnownPoses() {
  Impl& m = *impl_;
  if (!m.poses_known) Fail("init known_poses: the poses of all images must be known");
  if (!m.focals_known) Fail("init known_poses: the focals of all images must be known");
  torch::NoGradGuard no_grad;
  const at::Tensor known = RawToPoses(m.im_poses);
  const at::Tensor focals = m.FocalsRaw().reshape({-1}).cpu();
  const at::Tensor pp = m.PrincipalPointsRaw().cpu();
  std::map<int, std::tuple<double, int, double>> best;  // image -> (score, edge, scale)
  for (int e = 0; e < m.num_edges; ++e) {
    const auto [i, j] = m.edges[e];
    // Upstream masks view j's points with view i's confidence and projects them with camera i's
    // intrinsics, which only holds when both images have one size (upstream fails otherwise):
    // kept there for parity; images of different sizes (portrait beside landscape) use view j's
    // own confidence and intrinsics, the camera that sees those pixels.
    const int cam = m.shapes[i] == m.shapes[j] ? i : j;
    const at::Tensor conf = cam == i ? m.ConfI(e) : m.ConfJ(e);
    const double thr = std::min(m.opt.min_conf_thr, conf.min().item<double>() - 0.1);
    const at::Tensor mask = conf > thr;
    const int own = m.BestOwnEdge(j);
    const auto pnp =
        m.SolvePnp(m.PredJ(e), mask, focals[cam].item<double>(), pp[cam][0].item<double>(),
                   pp[cam][1].item<double>(), own >= 0 ? m.PredI(own) : at::Tensor(),
                   own >= 0 ? m.ConfI(own) : at::Tensor());
    if (!pnp) Fail("init known_poses: PnP failed for edge (", i, ", ", j, ")");
    const at::Tensor rel = torch::stack({Eye4(m.fopt), pnp->cam_to_world.to(m.fopt)});
    const at::Tensor targets = torch::stack({known[i], known[j]});
    const Similarity sim = AlignMultiplePoses(rel, targets);
    m.SetPwPose(e, sim);
    const double score = m.ConfI(e).mean().item<double>();
    auto it = best.find(i);
    if (it == best.end() || score > std::get<0>(it->second)) best[i] = {score, e, sim.scale};
  }
  for (int i = 0; i < m.n; ++i) {
    auto it = best.find(i);
    if (it == best.end()) Fail("init known_poses: image ", i, " is the first view of no pair");
    const auto [score, e, s] = it->second;
    (void)score;
    m.SetDepthmap(i, m.PredI(e).select(-1, 2) * s);
  }
}

}  // namespace test3r::align
