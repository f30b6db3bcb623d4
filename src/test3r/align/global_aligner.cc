#include "test3r/align/global_aligner.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <cmath>
#include <set>

#include "test3r/align/aligner_impl.h"
#include "test3r/align/alignment_loss.h"
#include "test3r/align/geometry.h"
#include "test3r/util/error.h"
#include "test3r/util/memory.h"

namespace test3r::align {
namespace {

at::Tensor ConfToWeight(const at::Tensor& conf, const std::string& mode) {
  if (mode == "log") return conf.log();
  if (mode == "sqrt") return conf.sqrt();
  if (mode == "m1") return conf - 1;
  if (mode == "id" || mode == "none") return conf.clone();
  Fail("bad confidence mode '", mode, "' (expected log, sqrt, m1, id or none)");
}

// [H, W, ...] (or an already flat [H*W]) -> [A, ...] zero padded (upstream _ravel_hw).
at::Tensor RavelPad(const at::Tensor& t, int64_t area) {
  std::vector<int64_t> shape = {t.dim() == 1 ? t.size(0) : t.size(0) * t.size(1)};
  for (int64_t d = 2; d < t.dim(); ++d) shape.push_back(t.size(d));
  at::Tensor flat = t.reshape(shape);
  if (flat.size(0) < area) {
    shape[0] = area - flat.size(0);
    flat = torch::cat({flat, torch::zeros(shape, flat.options())});
  }
  return flat;
}

// The points as the aligner keeps them: float32 or float16 (compact) as given, on `fopt`'s device;
// any other dtype becomes float32.
at::Tensor StoredPoints(const at::Tensor& t, const at::TensorOptions& fopt) {
  const at::ScalarType type = t.scalar_type() == at::kHalf ? at::kHalf : at::kFloat;
  return t.detach().to(fopt.dtype(type)).contiguous();
}

// Confidences: float32, bfloat16 or float16 as given; any other dtype becomes float32.
at::Tensor StoredConfidence(const at::Tensor& t, const at::TensorOptions& fopt) {
  const at::ScalarType s = t.scalar_type();
  const at::ScalarType type = s == at::kHalf || s == at::kBFloat16 ? s : at::kFloat;
  return t.detach().to(fopt.dtype(type)).contiguous();
}

// A weight map flattened to [H*W]: float16 for compact inputs where every value fits (the
// "log" and "sqrt" weights of any confidence a network gives), else float32.
at::Tensor StoredWeight(const at::Tensor& w, bool compact) {
  const at::Tensor flat = w.reshape({-1}).contiguous();
  if (compact && flat.abs().max().item<double>() <= 65504) return flat.to(at::kHalf);
  return flat;
}

const char* const kParamNames[] = {"pw_poses",     "pw_adaptors", "im_poses",
                                   "im_depthmaps", "im_focals",   "im_pp"};

}  // namespace

// ---------------------------------------------------------------------------------------------
// Impl: parameters and forward

at::Tensor& GlobalAligner::Impl::Param(const std::string& name) {
  return const_cast<at::Tensor&>(static_cast<const Impl*>(this)->Param(name));
}

const at::Tensor& GlobalAligner::Impl::Param(const std::string& name) const {
  if (name == "pw_poses") return pw_poses;
  if (name == "pw_adaptors") return pw_adaptors;
  if (name == "im_poses") return im_poses;
  if (name == "im_depthmaps") return im_depthmaps;
  if (name == "im_focals") return im_focals;
  if (name == "im_pp") return im_pp;
  Fail("unknown global-alignment parameter '", name,
       "' (pw_poses, pw_adaptors, im_poses, im_depthmaps, im_focals, im_pp)");
}

bool GlobalAligner::Impl::Trainable(const std::string& name) const {
  if (name == "pw_poses" || name == "im_depthmaps") return true;
  if (name == "pw_adaptors") return opt.allow_pw_adaptors;
  if (name == "im_poses") return !poses_known;
  if (name == "im_focals") return !focals_known;
  if (name == "im_pp") return opt.optimize_pp && !pp_known;
  Param(name);  // throws
  return false;
}

at::Tensor GlobalAligner::Impl::FocalsRaw() const { return (im_focals / opt.focal_break).exp(); }

at::Tensor GlobalAligner::Impl::PrincipalPointsRaw() const { return pp0 + 10 * im_pp; }

at::Tensor GlobalAligner::Impl::WorldPts() const {
  const at::Tensor focals = FocalsRaw().unsqueeze(1);         // [n, 1, 1]
  const at::Tensor pp = PrincipalPointsRaw().unsqueeze(1);    // [n, 1, 2]
  const at::Tensor depth = im_depthmaps.exp().unsqueeze(-1);  // [n, A, 1]
  const at::Tensor rel = torch::cat({depth * (grid - pp) / focals, depth}, -1);
  const at::Tensor q = im_poses.narrow(1, 0, 4);
  const at::Tensor rot = QuatToRotmat(q / q.norm(2, -1, true));  // [n, 3, 3]
  const at::Tensor trans = SignedExpm1(im_poses.narrow(1, 4, 3));
  return torch::matmul(rel, rot.transpose(1, 2)) + trans.unsqueeze(1);
}

at::Tensor GlobalAligner::Impl::PwScale() const {
  const at::Tensor log_s = pw_poses.select(1, 7);
  at::Tensor scale = log_s.exp();
  if (norm_pw_scale) scale = scale * (-log_s.mean() + std::log(opt.base_scale)).exp();
  return scale;
}

at::Tensor GlobalAligner::Impl::Adaptors() const {
  at::Tensor adapt = torch::cat({pw_adaptors.narrow(1, 0, 1), pw_adaptors}, -1);
  if (norm_pw_scale) adapt = adapt - adapt.mean(1, true);
  return (adapt / opt.pw_break).exp();
}

at::Tensor GlobalAligner::Impl::Loss() const {
  const at::Tensor scale = PwScale();
  const at::Tensor q = pw_poses.narrow(1, 0, 4);
  const at::Tensor rot = QuatToRotmat(q / q.norm(2, -1, true)) * scale.view({-1, 1, 1});
  const at::Tensor trans = SignedExpm1(pw_poses.narrow(1, 4, 3)) * scale.view({-1, 1});
  if (!adaptors_active && FusedPairwiseLossAvailable(im_depthmaps)) {
    PairwiseTerm term{pred_i, pred_j,       weight_i,     weight_j,        ei,
                      ej,     total_area_i, total_area_j, opt.dist == "l1"};
    return FusedPairwiseLoss(WorldPts(), rot, trans, term);
  }
  MakeStacks();
  at::Tensor pi = stacked_pred_i, pj = stacked_pred_j;
  if (adaptors_active) {
    const at::Tensor adapt = Adaptors().unsqueeze(1);
    pi = adapt * pi;
    pj = adapt * pj;
  }
  const at::Tensor rot_t = rot.transpose(1, 2);
  const at::Tensor aligned_i = torch::matmul(pi, rot_t) + trans.unsqueeze(1);
  const at::Tensor aligned_j = torch::matmul(pj, rot_t) + trans.unsqueeze(1);
  const at::Tensor pts = WorldPts();
  const at::Tensor di = pts.index_select(0, ei) - aligned_i;
  const at::Tensor dj = pts.index_select(0, ej) - aligned_j;
  at::Tensor li, lj;
  if (opt.dist == "l1") {
    li = di.norm(2, -1);
    lj = dj.norm(2, -1);
  } else {
    li = di.square().sum(-1);
    lj = dj.square().sum(-1);
  }
  return (li * stacked_weight_i).sum() / total_area_i +
         (lj * stacked_weight_j).sum() / total_area_j;
}

void GlobalAligner::Impl::MakeStacks() const {
  if (stacked_pred_i.defined()) return;
  torch::NoGradGuard no_grad;
  std::vector<at::Tensor> pi, pj, wi, wj;
  for (int e = 0; e < num_edges; ++e) {
    pi.push_back(RavelPad(PredI(e), max_area));
    pj.push_back(RavelPad(PredJ(e), max_area));
    wi.push_back(RavelPad(weight_i[e].to(fopt), max_area));
    wj.push_back(RavelPad(weight_j[e].to(fopt), max_area));
  }
  stacked_pred_i = torch::stack(pi);
  stacked_pred_j = torch::stack(pj);
  stacked_weight_i = torch::stack(wi);
  stacked_weight_j = torch::stack(wj);
}

// ---------------------------------------------------------------------------------------------
// Construction

GlobalAligner::GlobalAligner(const PairPredictions& pairs, const GlobalAlignOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.opt = options;
  if (options.dist != "l1" && options.dist != "l2")
    Fail("bad global-alignment distance '", options.dist, "' (expected l1 or l2)");
  if (options.schedule != "cosine" && options.schedule != "linear")
    Fail("bad learning-rate schedule '", options.schedule, "' (expected cosine or linear)");
  if (options.init != "mst" && options.init != "known_poses" && options.init != "none")
    Fail("bad global-alignment init '", options.init, "' (expected mst, known_poses or none)");
  if (options.niter < 0) Fail("global alignment: niter must be >= 0, got ", options.niter);
  if (!(options.base_scale > 0)) Fail("global alignment: base_scale must be > 0");

  const size_t ne = pairs.edges.size();
  if (ne == 0) Fail("global alignment: no pairs");
  if (pairs.pts3d_i.size() != ne || pairs.pts3d_j.size() != ne || pairs.conf_i.size() != ne ||
      pairs.conf_j.size() != ne)
    Fail("global alignment: ", ne, " edges but ", pairs.pts3d_i.size(), "/", pairs.conf_i.size(),
         "/", pairs.pts3d_j.size(), "/", pairs.conf_j.size(), " predictions");
  m.edges = pairs.edges;
  m.num_edges = static_cast<int>(ne);
  std::set<int> ids;
  for (const Edge& e : m.edges) {
    if (e.first < 0 || e.second < 0) Fail("global alignment: negative image index in pairs");
    ids.insert(e.first);
    ids.insert(e.second);
  }
  m.n = *ids.rbegin() + 1;
  if (static_cast<int>(ids.size()) != m.n)
    Fail("global alignment: bad pair indices, some image in [0, ", m.n, ") is in no pair");
  if (m.n < 2) Fail("global alignment: need at least 2 images");

  m.fopt = pairs.pts3d_i[0].options().dtype(torch::kFloat32);
  m.shapes.assign(m.n, {-1, -1});
  auto check_shape = [&](int img, const at::Tensor& pts, const at::Tensor& conf) {
    if (pts.dim() != 3 || pts.size(2) != 3)
      Fail("global alignment: image ", img, " points must be [H, W, 3], got ", pts.sizes());
    if (conf.dim() != 2 || conf.size(0) != pts.size(0) || conf.size(1) != pts.size(1))
      Fail("global alignment: image ", img, " confidence ", conf.sizes(), " vs points ",
           pts.sizes());
    const std::pair<int64_t, int64_t> hw = {pts.size(0), pts.size(1)};
    if (m.shapes[img].first >= 0 && m.shapes[img] != hw)
      Fail("global alignment: incorrect shape for image ", img);
    m.shapes[img] = hw;
  };
  for (size_t e = 0; e < ne; ++e) {
    const auto [i, j] = m.edges[e];
    check_shape(i, pairs.pts3d_i[e], pairs.conf_i[e]);
    check_shape(j, pairs.pts3d_j[e], pairs.conf_j[e]);
    m.pred_i.push_back(StoredPoints(pairs.pts3d_i[e], m.fopt));
    m.pred_j.push_back(StoredPoints(pairs.pts3d_j[e], m.fopt));
    m.conf_i.push_back(StoredConfidence(pairs.conf_i[e], m.fopt));
    m.conf_j.push_back(StoredConfidence(pairs.conf_j[e], m.fopt));
  }
  for (const auto& [h, w] : m.shapes) m.max_area = std::max(m.max_area, h * w);

  torch::NoGradGuard no_grad;
  // im_conf = max over the edges (starting from zeros), edge scores.
  for (int i = 0; i < m.n; ++i)
    m.im_conf.push_back(torch::zeros({m.shapes[i].first, m.shapes[i].second}, m.fopt));
  for (size_t e = 0; e < ne; ++e) {
    const auto [i, j] = m.edges[e];
    const at::Tensor ci = m.ConfI(static_cast<int>(e)), cj = m.ConfJ(static_cast<int>(e));
    m.im_conf[i] = torch::maximum(m.im_conf[i], ci);
    m.im_conf[j] = torch::maximum(m.im_conf[j], cj);
    m.edge_scores.push_back((ci.mean() * cj.mean()).item<double>());
    const bool compact = m.conf_i[e].scalar_type() != torch::kFloat32;
    m.weight_i.push_back(StoredWeight(ConfToWeight(ci, options.conf), compact));
    m.weight_j.push_back(StoredWeight(ConfToWeight(cj, options.conf), compact));
  }

  std::vector<at::Tensor> grids;
  std::vector<int64_t> vi, vj;
  for (size_t e = 0; e < ne; ++e) {
    vi.push_back(m.edges[e].first);
    vj.push_back(m.edges[e].second);
    m.total_area_i +=
        static_cast<double>(m.shapes[m.edges[e].first].first * m.shapes[m.edges[e].first].second);
    m.total_area_j +=
        static_cast<double>(m.shapes[m.edges[e].second].first * m.shapes[m.edges[e].second].second);
  }
  const auto long_opt = m.fopt.dtype(torch::kInt64);
  m.ei = torch::tensor(vi, torch::kInt64).to(long_opt.device());
  m.ej = torch::tensor(vj, torch::kInt64).to(long_opt.device());
  std::vector<double> pp;
  for (const auto& [h, w] : m.shapes) {
    grids.push_back(RavelPad(XyGrid(w, h, m.fopt), m.max_area));
    pp.push_back(static_cast<double>(w) / 2);
    pp.push_back(static_cast<double>(h) / 2);
  }
  m.grid = torch::stack(grids);
  m.pp0 = torch::tensor(pp, torch::kFloat64).view({m.n, 2}).to(m.fopt);

  // Parameters, initialised as upstream's constructor (random poses and depths).
  auto gen = at::make_generator<at::CPUGeneratorImpl>(options.seed);
  const auto cpu = torch::TensorOptions().dtype(torch::kFloat32);
  m.pw_poses = torch::randn({m.num_edges, 8}, gen, cpu).to(m.fopt);
  m.pw_adaptors = torch::zeros({m.num_edges, 2}, m.fopt);
  m.im_depthmaps = (torch::randn({m.n, m.max_area}, gen, cpu) / 10 - 3).to(m.fopt);
  m.im_poses = torch::randn({m.n, 7}, gen, cpu).to(m.fopt);
  std::vector<float> log_f;
  for (const auto& [h, w] : m.shapes)
    log_f.push_back(
        static_cast<float>(options.focal_break * std::log(static_cast<double>(std::max(h, w)))));
  m.im_focals = torch::tensor(log_f, torch::kFloat32).view({m.n, 1}).to(m.fopt);
  m.im_pp = torch::zeros({m.n, 2}, m.fopt);

  // Known quantities (preset_pose / preset_focal / preset_principal_point).
  if (options.known_poses.defined()) {
    if (options.known_poses.dim() != 3 || options.known_poses.size(0) != m.n ||
        options.known_poses.size(1) != 4 || options.known_poses.size(2) != 4)
      Fail("known poses: expected [", m.n, ", 4, 4], got ", options.known_poses.sizes());
    const at::Tensor poses = options.known_poses.to(torch::kCPU, torch::kFloat32);
    for (int i = 0; i < m.n; ++i) m.SetImPose(i, poses[i]);
    m.poses_known = true;
    m.norm_pw_scale = false;  // upstream ends preset_pose with norm_pw_scale = False
  }
  if (options.known_focals.defined()) {
    if (options.known_focals.numel() != m.n)
      Fail("known focals: expected ", m.n, " values, got ", options.known_focals.sizes());
    const at::Tensor f = options.known_focals.reshape({-1}).to(torch::kCPU, torch::kFloat64);
    for (int i = 0; i < m.n; ++i) m.SetFocal(i, f[i].item<double>());
    m.focals_known = true;
  }
  if (options.focal_priors.defined() && !m.focals_known) {
    if (options.focal_priors.numel() != m.n)
      Fail("focal priors: expected ", m.n, " values, got ", options.focal_priors.sizes());
    const at::Tensor f = options.focal_priors.reshape({-1}).to(torch::kCPU, torch::kFloat64);
    std::vector<float> optimised(m.n, 1.0f);
    for (int i = 0; i < m.n; ++i) {
      const double prior = f[i].item<double>();
      if (!std::isfinite(prior) || prior < 0)
        Fail("focal priors: image ", i, " has ", prior, " (expected > 0 pixels, or 0 for none)");
      m.focal_priors.push_back(prior);
      if (prior > 0) {
        m.SetFocal(i, prior);
        if (options.fix_focal_priors) optimised[i] = 0.0f;
      }
    }
    if (options.fix_focal_priors)
      m.focal_grad_mask = torch::tensor(optimised, torch::kFloat32).view({m.n, 1}).to(m.fopt);
  }
  if (options.known_pp.defined()) {
    if (options.known_pp.dim() != 2 || options.known_pp.size(0) != m.n ||
        options.known_pp.size(1) != 2)
      Fail("known principal points: expected [", m.n, ", 2], got ", options.known_pp.sizes());
    m.im_pp.copy_((options.known_pp.to(m.fopt) - m.pp0) / 10);
    m.pp_known = true;
  }
  m.adaptors_active = options.allow_pw_adaptors;
  for (const char* name : kParamNames) m.Param(name).set_requires_grad(m.Trainable(name));
}

GlobalAligner::~GlobalAligner() = default;

int GlobalAligner::num_images() const { return impl_->n; }
int GlobalAligner::num_edges() const { return impl_->num_edges; }
const std::vector<Edge>& GlobalAligner::edges() const { return impl_->edges; }
const std::vector<std::pair<int64_t, int64_t>>& GlobalAligner::image_shapes() const {
  return impl_->shapes;
}
const GlobalAlignOptions& GlobalAligner::options() const { return impl_->opt; }

void GlobalAligner::Init() {
  if (impl_->opt.init == "mst") {
    InitMst();
  } else if (impl_->opt.init == "known_poses") {
    InitKnownPoses();
  }
}

// ---------------------------------------------------------------------------------------------
// Optimisation

at::Tensor GlobalAligner::Loss() const { return impl_->Loss(); }

double GlobalAligner::LearningRate(const std::string& schedule, int iteration, int niter, double lr,
                                   double lr_min) {
  const double t = niter > 0 ? static_cast<double>(iteration) / niter : 0.0;
  if (schedule == "cosine") return lr_min + (lr - lr_min) * (1 + std::cos(t * M_PI)) / 2;
  if (schedule == "linear") return lr + (lr_min - lr) * t;
  Fail("bad learning-rate schedule '", schedule, "' (expected cosine or linear)");
}

std::vector<std::string> GlobalAligner::TrainableNames() const {
  std::vector<std::string> names;
  for (const char* name : kParamNames)
    if (impl_->Trainable(name)) names.push_back(name);
  return names;
}

at::Tensor GlobalAligner::Raw(const std::string& name) const {
  return impl_->Param(name).detach().clone();
}

void GlobalAligner::SetRaw(const std::string& name, const at::Tensor& value) {
  at::Tensor& p = impl_->Param(name);
  if (!value.sizes().equals(p.sizes()))
    Fail("raw parameter ", name, ": expected ", p.sizes(), ", got ", value.sizes());
  torch::NoGradGuard no_grad;
  p.copy_(value.to(p.options()));
  if (name == "pw_adaptors")
    impl_->adaptors_active = impl_->opt.allow_pw_adaptors || p.abs().max().item<double>() > 0;
}

std::map<std::string, at::Tensor> GlobalAligner::Gradients() const {
  const std::vector<std::string> names = TrainableNames();
  std::vector<at::Tensor> params;
  for (const std::string& name : names) params.push_back(impl_->Param(name));
  const at::Tensor loss = impl_->Loss();
  const auto grads = torch::autograd::grad({loss}, params);
  std::map<std::string, at::Tensor> out;
  for (size_t k = 0; k < names.size(); ++k) out[names[k]] = grads[k];
  return out;
}

void GlobalAligner::AdamStep(const std::map<std::string, at::Tensor>& grads, double lr) {
  Impl& m = *impl_;
  torch::NoGradGuard no_grad;
  const double b1 = m.opt.adam_beta1, b2 = m.opt.adam_beta2;
  for (const auto& [name, grad] : grads) {
    if (!m.Trainable(name)) Fail("Adam step: parameter ", name, " is not trainable");
    at::Tensor& p = m.Param(name);
    Impl::AdamState& st = m.adam[name];
    if (!st.exp_avg.defined()) {
      st.exp_avg = torch::zeros_like(p);
      st.exp_avg_sq = torch::zeros_like(p);
    }
    at::Tensor g = grad.to(p.options());
    // A fixed focal prior: its gradient is 0 at every step, so Adam never moves it.
    if (name == "im_focals" && m.focal_grad_mask.defined()) g = g * m.focal_grad_mask;
    st.step += 1;
    // Same operations, in the same order, as torch.optim.Adam (single-tensor path).
    st.exp_avg.mul_(b1).add_(g, 1 - b1);
    st.exp_avg_sq.mul_(b2).addcmul_(g, g, 1 - b2);
    const double bias1 = 1 - std::pow(b1, static_cast<double>(st.step));
    const double bias2 = 1 - std::pow(b2, static_cast<double>(st.step));
    const double step_size = lr / bias1;
    const at::Tensor denom = (st.exp_avg_sq.sqrt() / std::sqrt(bias2)).add_(m.opt.adam_eps);
    p.addcdiv_(st.exp_avg, denom, -step_size);
  }
}

double GlobalAligner::Step(int iteration) {
  Impl& m = *impl_;
  const double lr = LearningRate(m.opt.schedule, iteration, m.opt.niter, m.opt.lr, m.opt.lr_min);
  const std::vector<std::string> names = TrainableNames();
  std::vector<at::Tensor> params;
  for (const std::string& name : names) params.push_back(m.Param(name));
  const at::Tensor loss = m.Loss();
  const auto grads = torch::autograd::grad({loss}, params);
  std::map<std::string, at::Tensor> by_name;
  for (size_t k = 0; k < names.size(); ++k) by_name[names[k]] = grads[k];
  AdamStep(by_name, lr);
  const double value = loss.item<double>();
  m.loss_curve.push_back(value);
  return value;
}

double GlobalAligner::Optimize(const ProgressCallback& progress) {
  if (impl_->opt.tune_malloc) TuneMallocForTensorLoops();
  double loss = std::numeric_limits<double>::infinity();
  for (int it = 0; it < impl_->opt.niter; ++it) {
    loss = Step(it);
    if (progress) progress(it, loss);
  }
  return loss;
}

const std::vector<double>& GlobalAligner::loss_curve() const { return impl_->loss_curve; }

// ---------------------------------------------------------------------------------------------
// Outputs

at::Tensor GlobalAligner::ImPoses() const { return RawToPoses(impl_->im_poses.detach()); }

at::Tensor GlobalAligner::Focals() const { return impl_->FocalsRaw().detach().reshape({-1}); }

at::Tensor GlobalAligner::PrincipalPoints() const { return impl_->PrincipalPointsRaw().detach(); }

std::vector<at::Tensor> GlobalAligner::Depthmaps() const {
  const at::Tensor depth = impl_->im_depthmaps.detach().exp();
  std::vector<at::Tensor> out;
  for (int i = 0; i < impl_->n; ++i) {
    const auto [h, w] = impl_->shapes[i];
    out.push_back(depth[i].narrow(0, 0, h * w).view({h, w}).clone());
  }
  return out;
}

std::vector<at::Tensor> GlobalAligner::Pts3d() const {
  torch::NoGradGuard no_grad;
  const at::Tensor pts = impl_->WorldPts();
  std::vector<at::Tensor> out;
  for (int i = 0; i < impl_->n; ++i) {
    const auto [h, w] = impl_->shapes[i];
    out.push_back(pts[i].narrow(0, 0, h * w).view({h, w, 3}).clone());
  }
  return out;
}

at::Tensor GlobalAligner::PwScales() const { return impl_->PwScale().detach(); }

at::Tensor GlobalAligner::PwPoses() const {
  torch::NoGradGuard no_grad;
  at::Tensor poses = RawToPoses(impl_->pw_poses);
  poses.narrow(1, 0, 3).mul_(impl_->PwScale().view({-1, 1, 1}));
  return poses;
}

std::vector<at::Tensor> GlobalAligner::ImConf() const { return impl_->im_conf; }

std::vector<at::Tensor> GlobalAligner::Masks() const {
  std::vector<at::Tensor> out;
  for (const at::Tensor& c : impl_->im_conf) out.push_back(c > impl_->opt.min_conf_thr);
  return out;
}

Scene GlobalAligner::GetScene() const {
  Scene scene;
  scene.poses_c2w = ImPoses();
  scene.focals = Focals();
  scene.principal_points = PrincipalPoints();
  scene.depthmaps = Depthmaps();
  scene.pts3d = Pts3d();
  scene.conf = ImConf();
  scene.masks = Masks();
  scene.loss_curve = impl_->loss_curve;
  scene.final_loss =
      scene.loss_curve.empty() ? impl_->Loss().item<double>() : scene.loss_curve.back();
  return scene;
}

Scene GlobalAlign(const PairPredictions& pairs, const GlobalAlignOptions& options,
                  const ProgressCallback& progress) {
  GlobalAligner aligner(pairs, options);
  aligner.Init();
  aligner.Optimize(progress);
  return aligner.GetScene();
}

}  // namespace test3r::align
