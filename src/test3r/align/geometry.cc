#include "test3r/align/geometry.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>

#include "test3r/util/error.h"

namespace test3r::align {

at::Tensor SignedExpm1(const at::Tensor& x) { return torch::sign(x) * torch::expm1(x.abs()); }

at::Tensor SignedLog1p(const at::Tensor& x) { return torch::sign(x) * torch::log1p(x.abs()); }

at::Tensor QuatToRotmat(const at::Tensor& quat) {
  if (quat.size(-1) != 4) Fail("QuatToRotmat: expected [..., 4], got ", quat.sizes());
  const auto q = quat.unbind(-1);
  const at::Tensor &x = q[0], &y = q[1], &z = q[2], &w = q[3];
  const at::Tensor x2 = x * x, y2 = y * y, z2 = z * z, w2 = w * w;
  const at::Tensor xy = x * y, xz = x * z, xw = x * w, yz = y * z, yw = y * w, zw = z * w;
  // Same expressions as RoMa (the w^2 form of the diagonal).
  at::Tensor row0 = torch::stack({x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)}, -1);
  at::Tensor row1 = torch::stack({2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)}, -1);
  at::Tensor row2 = torch::stack({2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2}, -1);
  return torch::stack({row0, row1, row2}, -2);
}

at::Tensor RotmatToQuat(const at::Tensor& rotmat) {
  if (rotmat.dim() < 2 || rotmat.size(-1) != 3 || rotmat.size(-2) != 3)
    Fail("RotmatToQuat: expected [..., 3, 3], got ", rotmat.sizes());
  const at::Tensor m =
      rotmat.detach().to(torch::kCPU, torch::kFloat64).reshape({-1, 3, 3}).contiguous();
  const int64_t n = m.size(0);
  at::Tensor out = torch::empty({n, 4}, torch::kFloat64);
  const double* src = m.data_ptr<double>();
  double* dst = out.data_ptr<double>();
  for (int64_t b = 0; b < n; ++b) {
    const double* r = src + 9 * b;
    auto at = [r](int i, int j) { return r[3 * i + j]; };
    const double decision[4] = {at(0, 0), at(1, 1), at(2, 2), at(0, 0) + at(1, 1) + at(2, 2)};
    int choice = 0;
    for (int k = 1; k < 4; ++k)
      if (decision[k] > decision[choice]) choice = k;  // first maximum, as numpy's argmax
    double q[4];
    if (choice != 3) {
      const int i = choice, j = (i + 1) % 3, k = (j + 1) % 3;
      q[i] = 1 - decision[3] + 2 * at(i, i);
      q[j] = at(j, i) + at(i, j);
      q[k] = at(k, i) + at(i, k);
      q[3] = at(k, j) - at(j, k);
    } else {
      q[0] = at(2, 1) - at(1, 2);
      q[1] = at(0, 2) - at(2, 0);
      q[2] = at(1, 0) - at(0, 1);
      q[3] = 1 + decision[3];
    }
    const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int k = 0; k < 4; ++k) dst[4 * b + k] = q[k] / norm;
  }
  std::vector<int64_t> shape(rotmat.sizes().begin(), rotmat.sizes().end() - 2);
  shape.push_back(4);
  return out.reshape(shape).to(rotmat.options());
}

at::Tensor RawToPoses(const at::Tensor& raw) {
  const at::Tensor q = raw.narrow(-1, 0, 4);
  const at::Tensor rot = QuatToRotmat(q / q.norm(2, -1, /*keepdim=*/true));
  const at::Tensor trans = SignedExpm1(raw.narrow(-1, 4, 3));
  at::Tensor top = torch::cat({rot, trans.unsqueeze(-1)}, -1);  // [N, 3, 4]
  at::Tensor bottom = torch::zeros({4}, raw.options());
  bottom[3] = 1;
  std::vector<int64_t> shape(top.sizes().begin(), top.sizes().end());
  shape[shape.size() - 2] = 1;
  return torch::cat({top, bottom.expand(shape)}, -2);
}

at::Tensor PoseToRaw(const at::Tensor& rotmat, const at::Tensor& translation, double scale) {
  const at::Tensor q = RotmatToQuat(rotmat).to(torch::kFloat32);
  const at::Tensor t = translation.detach().to(torch::kCPU, torch::kFloat32).reshape({3});
  return torch::cat({q, SignedLog1p(t / scale)});
}

at::Tensor Similarity::Matrix(bool with_scale) const {
  at::Tensor trf = torch::eye(4, torch::kFloat32);
  const double s = with_scale ? scale : 1.0;
  trf.slice(0, 0, 3).slice(1, 0, 3).copy_(rotation.to(torch::kCPU, torch::kFloat32) * s);
  trf.slice(0, 0, 3).select(1, 3).copy_(translation.to(torch::kCPU, torch::kFloat32).reshape({3}));
  return trf;
}

namespace {

// The weighted first and second moments Umeyama needs, in double.
struct Moments {
  double xmean[3] = {0, 0, 0}, ymean[3] = {0, 0, 0};
  double cov[9] = {0};  // sum_k w_k (y_k - ymean)(x_k - xmean)^T, weights summing to 1
  double sig2x = 0;     // sum_k w_k |x_k - xmean|^2
};

// One pass over float32 CPU points (no float64 copies), by the identities
// E[(y - Ey)(x - Ex)^T] = E[y x^T] - Ey Ex^T and E|x - Ex|^2 = E|x|^2 - |Ex|^2; the sums are in
// double, so the cancellation costs a few of its 16 digits.
Moments MomentsOnePass(const float* x, const float* y, const float* w, int64_t n) {
  double sw = 0, sx[3] = {0, 0, 0}, sy[3] = {0, 0, 0}, syx[9] = {0}, sxx = 0;
  for (int64_t k = 0; k < n; ++k) {
    const double wk = w ? w[k] : 1.0;
    const double x0 = x[3 * k], x1 = x[3 * k + 1], x2 = x[3 * k + 2];
    const double y0 = y[3 * k], y1 = y[3 * k + 1], y2 = y[3 * k + 2];
    sw += wk;
    sx[0] += wk * x0, sx[1] += wk * x1, sx[2] += wk * x2;
    sy[0] += wk * y0, sy[1] += wk * y1, sy[2] += wk * y2;
    const double wy[3] = {wk * y0, wk * y1, wk * y2};
    for (int a = 0; a < 3; ++a) {
      syx[3 * a] += wy[a] * x0;
      syx[3 * a + 1] += wy[a] * x1;
      syx[3 * a + 2] += wy[a] * x2;
    }
    sxx += wk * (x0 * x0 + x1 * x1 + x2 * x2);
  }
  Moments m;
  for (int a = 0; a < 3; ++a) {
    m.xmean[a] = sx[a] / sw;
    m.ymean[a] = sy[a] / sw;
  }
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) m.cov[3 * a + b] = syx[3 * a + b] / sw - m.ymean[a] * m.xmean[b];
  m.sig2x =
      sxx / sw - (m.xmean[0] * m.xmean[0] + m.xmean[1] * m.xmean[1] + m.xmean[2] * m.xmean[2]);
  return m;
}

// The same moments with tensor ops (other devices and dtypes), centring first.
Moments MomentsWithTensors(const at::Tensor& x_in, const at::Tensor& y_in, const at::Tensor& w_in) {
  const at::Tensor x = x_in.to(torch::kFloat64);
  const at::Tensor y = y_in.to(x.device(), torch::kFloat64);
  at::Tensor w = w_in.defined()
                     ? w_in.to(x.device(), torch::kFloat64)
                     : torch::full({x.size(0)}, 1.0 / static_cast<double>(x.size(0)), x.options());
  w = w / w.sum();
  const at::Tensor wc = w.unsqueeze(1);
  const at::Tensor xmean = (wc * x).sum(0), ymean = (wc * y).sum(0);
  const at::Tensor xhat = x - xmean, yhat = y - ymean;
  const at::Tensor cov = (yhat * wc).t().mm(xhat).cpu().contiguous();
  Moments m;
  const at::Tensor xm = xmean.cpu(), ym = ymean.cpu();
  for (int a = 0; a < 3; ++a) {
    m.xmean[a] = xm[a].item<double>();
    m.ymean[a] = ym[a].item<double>();
  }
  std::copy(cov.data_ptr<double>(), cov.data_ptr<double>() + 9, m.cov);
  m.sig2x = (w * xhat.square().sum(1)).sum().item<double>();
  return m;
}

}  // namespace

Similarity RigidPointsRegistration(const at::Tensor& x_in, const at::Tensor& y_in,
                                   const at::Tensor& weights_in, bool compute_scaling) {
  const at::Tensor x = x_in.detach().reshape({-1, 3});
  const at::Tensor y = y_in.detach().reshape({-1, 3});
  if (x.size(0) != y.size(0) || x.size(0) == 0)
    Fail("rigid registration: ", x.size(0), " source vs ", y.size(0), " target points");
  at::Tensor w;
  if (weights_in.defined()) {
    w = weights_in.detach().reshape({-1});
    if (w.size(0) != x.size(0)) Fail("rigid registration: ", w.size(0), " weights for ", x.size(0));
  }
  auto cpu_float = [](const at::Tensor& t) {
    return !t.defined() || (t.device().is_cpu() && t.scalar_type() == at::kFloat);
  };
  Moments mo;
  if (cpu_float(x) && cpu_float(y) && cpu_float(w)) {
    const at::Tensor xc = x.contiguous(), yc = y.contiguous();
    const at::Tensor wc = w.defined() ? w.contiguous() : at::Tensor();
    mo = MomentsOnePass(xc.data_ptr<float>(), yc.data_ptr<float>(),
                        wc.defined() ? wc.data_ptr<float>() : nullptr, xc.size(0));
  } else {
    mo = MomentsWithTensors(x, y, w);
  }
  const auto f64 = torch::TensorOptions().dtype(torch::kFloat64);
  const at::Tensor m = torch::from_blob(mo.cov, {3, 3}, f64).clone();  // sum_k w_k y_k x_k^T
  const at::Tensor xmean = torch::from_blob(mo.xmean, {3}, f64).clone();
  const at::Tensor ymean = torch::from_blob(mo.ymean, {3}, f64).clone();

  auto [u, s, v] = torch::svd(m);  // m = u diag(s) v^T
  const double det = torch::det(u.mm(v.t())).item<double>();
  at::Tensor d = torch::ones({3}, torch::kFloat64);
  if (det < 0) d[2] = -1;
  Similarity out;
  out.rotation = u.mm(torch::diag(d)).mm(v.t());
  out.scale = compute_scaling ? (s * d).sum().item<double>() / mo.sig2x : 1.0;
  out.translation = ymean - out.scale * out.rotation.mv(xmean);
  return out;
}

at::Tensor Geotrf(const at::Tensor& transform, const at::Tensor& pts) {
  if (transform.dim() < 2 || transform.size(-1) != 4 || transform.size(-2) != 4)
    Fail("Geotrf: expected [..., 4, 4] transforms, got ", transform.sizes());
  if (pts.size(-1) != 3) Fail("Geotrf: expected [..., 3] points, got ", pts.sizes());
  const at::Tensor rot = transform.narrow(-2, 0, 3).narrow(-1, 0, 3);
  const at::Tensor trans = transform.narrow(-2, 0, 3).select(-1, 3);
  if (transform.dim() == 2) return torch::matmul(pts, rot.t()) + trans;
  const int64_t nb = transform.dim() - 2;
  int64_t batch = 1;
  for (int64_t k = 0; k < nb; ++k) {
    if (pts.size(k) != transform.size(k)) Fail("Geotrf: batch size does not match");
    batch *= transform.size(k);
  }
  const at::Tensor flat = pts.reshape({batch, -1, 3});
  const at::Tensor out =
      torch::bmm(flat, rot.reshape({batch, 3, 3}).transpose(1, 2)) + trans.reshape({batch, 1, 3});
  return out.reshape(pts.sizes());
}

at::Tensor InvertPose(const at::Tensor& pose) { return torch::linalg_inv(pose); }

at::Tensor XyGrid(int64_t width, int64_t height, const at::TensorOptions& options) {
  const at::Tensor xs = torch::arange(width, options).view({1, width}).expand({height, width});
  const at::Tensor ys = torch::arange(height, options).view({height, 1}).expand({height, width});
  return torch::stack({xs, ys}, -1);
}

at::Tensor DepthmapToPts3d(const at::Tensor& depth, double focal, double cx, double cy,
                           const at::Tensor& cam_to_world) {
  if (depth.dim() != 2) Fail("DepthmapToPts3d: expected [H, W], got ", depth.sizes());
  const at::Tensor grid = XyGrid(depth.size(1), depth.size(0), depth.options());
  const at::Tensor u = grid.select(-1, 0), v = grid.select(-1, 1);
  at::Tensor pts = torch::stack({(u - cx) * depth / focal, (v - cy) * depth / focal, depth}, -1);
  if (cam_to_world.defined()) pts = Geotrf(cam_to_world.to(pts.options()), pts);
  return pts;
}

at::Tensor EstimateFocalWeiszfeld(const at::Tensor& pts3d, const at::Tensor& pp, int iterations) {
  if (pts3d.dim() != 4 || pts3d.size(3) != 3)
    Fail("EstimateFocalWeiszfeld: expected [B, H, W, 3], got ", pts3d.sizes());
  const int64_t b = pts3d.size(0), h = pts3d.size(1), w = pts3d.size(2);
  const at::Tensor pixels =
      XyGrid(w, h, pts3d.options()).view({1, -1, 2}) - pp.to(pts3d.options()).view({-1, 1, 2});
  const at::Tensor pts = pts3d.reshape({b, h * w, 3});
  const at::Tensor xy_over_z =
      (pts.narrow(-1, 0, 2) / pts.narrow(-1, 2, 1)).nan_to_num(0.0, 0.0, 0.0);
  const at::Tensor dot_xy_px = (xy_over_z * pixels).sum(-1);
  const at::Tensor dot_xy_xy = xy_over_z.square().sum(-1);
  at::Tensor focal = dot_xy_px.mean(1) / dot_xy_xy.mean(1);
  for (int it = 0; it < iterations; ++it) {
    const at::Tensor dis = (pixels - focal.view({-1, 1, 1}) * xy_over_z).norm(2, -1);
    const at::Tensor wgt = dis.clamp_min(1e-8).reciprocal();
    focal = (wgt * dot_xy_px).mean(1) / (wgt * dot_xy_xy).mean(1);
  }
  return focal.clamp_min(0.0);  // upstream clips to [0 * focal_base, inf]
}

double EstimateFocal(const at::Tensor& pts3d) {
  if (pts3d.dim() != 3 || pts3d.size(2) != 3)
    Fail("EstimateFocal: expected [H, W, 3], got ", pts3d.sizes());
  const double h = static_cast<double>(pts3d.size(0)), w = static_cast<double>(pts3d.size(1));
  const at::Tensor pp = torch::tensor({w / 2, h / 2}, pts3d.options());
  return EstimateFocalWeiszfeld(pts3d.unsqueeze(0), pp).item<double>();
}

double RotationAngleDeg(const at::Tensor& r1, const at::Tensor& r2) {
  const at::Tensor a =
      r1.detach().narrow(-2, 0, 3).narrow(-1, 0, 3).to(torch::kCPU, torch::kFloat64);
  const at::Tensor b =
      r2.detach().narrow(-2, 0, 3).narrow(-1, 0, 3).to(torch::kCPU, torch::kFloat64);
  // |R1 - R2|_F = 2 sqrt(2) sin(theta / 2), accurate for small angles.
  const double frob = (a - b).norm().item<double>();
  const double half = std::asin(std::min(1.0, frob / (2.0 * std::sqrt(2.0))));
  return 2.0 * half * 180.0 / M_PI;
}

}  // namespace test3r::align
