#include "test3r/model/heads.h"

#include <torch/torch.h>

namespace test3r::model {

namespace F = torch::nn::functional;
namespace nn = torch::nn;

// Without AVX-512 the float32 kernel runs on the bf16 values, since LibTorch 1.13's bf16
// convolution there sums in bf16 (several % off); the bias is added before the one rounding.
at::Tensor LayerForward(nn::Conv2dImpl& conv, const at::Tensor& x) {
  const at::Tensor& w = conv.weight;
  if (!Bf16ProductsInFloat(w)) return conv.forward(x.to(w.scalar_type()));
  const auto& o = conv.options;
  const at::Tensor b = conv.bias.defined() ? conv.bias.to(at::kFloat) : at::Tensor();
  return F::conv2d(x.to(w.scalar_type()).to(at::kFloat), w.to(at::kFloat),
                   F::Conv2dFuncOptions()
                       .bias(b)
                       .stride(o.stride())
                       .padding(o.padding())
                       .dilation(o.dilation())
                       .groups(o.groups()))
      .to(w.scalar_type());
}

at::Tensor LayerForward(nn::ConvTranspose2dImpl& conv, const at::Tensor& x) {
  const at::Tensor& w = conv.weight;
  if (!Bf16ProductsInFloat(w)) return conv.forward(x.to(w.scalar_type()));
  const auto& o = conv.options;
  const at::Tensor b = conv.bias.defined() ? conv.bias.to(at::kFloat) : at::Tensor();
  // A transposed convolution's padding is always the explicit array: a c10::variant in LibTorch
  // 1.13, a std::variant in 2.x.
#if TORCH_VERSION_MAJOR >= 2
  const auto& padding = std::get<torch::ExpandingArray<2>>(o.padding());
#else
  const auto& padding = c10::get<torch::ExpandingArray<2>>(o.padding());
#endif
  return at::conv_transpose2d(x.to(w.scalar_type()).to(at::kFloat), w.to(at::kFloat), b, o.stride(),
                              padding, o.output_padding(), o.groups(), o.dilation())
      .to(w.scalar_type());
}

at::Tensor LayerForward(nn::LinearImpl& linear, const at::Tensor& x) {
  const at::Tensor& w = linear.weight;
  if (!Bf16ProductsInFloat(w)) return linear.forward(x.to(w.scalar_type()));
  const at::Tensor b = linear.bias.defined() ? linear.bias.to(at::kFloat) : at::Tensor();
  return F::linear(x.to(w.scalar_type()).to(at::kFloat), w.to(at::kFloat), b).to(w.scalar_type());
}

namespace {

// A Sequential of the heads' layers, each convolution through LayerForward.
at::Tensor RunLayers(nn::SequentialImpl& layers, at::Tensor x) {
  for (auto& layer : layers) {
    if (auto* conv = layer.ptr()->as<nn::Conv2d>()) {
      x = LayerForward(*conv, x);
    } else if (auto* up = layer.ptr()->as<nn::ConvTranspose2d>()) {
      x = LayerForward(*up, x);
    } else {
      x = layer.forward(x);
    }
  }
  return x;
}

}  // namespace

HeadOutput PostProcess(const at::Tensor& raw, const ModelConfig& config) {
  at::Tensor fmap = raw.permute({0, 2, 3, 1});
  HeadOutput out;
  at::Tensor xyz = fmap.slice(-1, 0, 3);
  const std::string& mode = config.depth_mode.mode;
  if (mode == "linear") {
    out.pts3d = xyz;
  } else {
    at::Tensor d = xyz.norm(2, -1, true);
    at::Tensor dir = xyz / d.clamp_min(1e-8);
    out.pts3d = mode == "square" ? dir * d.square() : dir * torch::expm1(d);
  }
  if (config.conf_mode) {
    const auto& cm = *config.conf_mode;
    at::Tensor x = fmap.select(-1, 3);
    if (cm.mode == "exp") {
      out.conf = cm.vmin + x.exp().clamp_max(cm.vmax - cm.vmin);
    } else {
      out.conf = (cm.vmax - cm.vmin) * torch::sigmoid(x) + cm.vmin;
    }
  }
  return out;
}

// ---- linear head ----

LinearHeadImpl::LinearHeadImpl(const ModelConfig& c) : patch_size(c.patch_size) {
  const int64_t channels = 3 + (c.has_conf() ? 1 : 0);
  proj = register_module("proj", nn::Linear(c.dec_embed_dim, channels * patch_size * patch_size));
}

at::Tensor LinearHeadImpl::forward_raw(const LayerTokens& tokens, int64_t H, int64_t W) {
  // [B, N, C*p*p]; the post-processing's exp runs in float32.
  at::Tensor feat = LayerForward(*proj, tokens.back()).to(at::kFloat);
  const int64_t B = feat.size(0);
  feat = feat.transpose(-1, -2).reshape({B, -1, H / patch_size, W / patch_size});
  return F::pixel_shuffle(feat, patch_size);
}

// ---- DPT ----

static nn::Conv2d Conv(int64_t in, int64_t out, int64_t k, int64_t stride = 1, int64_t pad = 0,
                       bool bias = true) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, k).stride(stride).padding(pad).bias(bias));
}

ResidualConvUnitImpl::ResidualConvUnitImpl(int64_t f) {
  conv1 = register_module("conv1", Conv(f, f, 3, 1, 1));
  conv2 = register_module("conv2", Conv(f, f, 3, 1, 1));
}

at::Tensor ResidualConvUnitImpl::forward(const at::Tensor& x) {
  // The residual sum in float32 (bf16 + float32 promotes), as in the transformer blocks.
  return LayerForward(*conv2, torch::relu(LayerForward(*conv1, torch::relu(x)))).to(at::kFloat) + x;
}

FeatureFusionImpl::FeatureFusionImpl(int64_t f) {
  out_conv = register_module("out_conv", Conv(f, f, 1));
  resConfUnit1 = register_module("resConfUnit1", ResidualConvUnit(f));
  resConfUnit2 = register_module("resConfUnit2", ResidualConvUnit(f));
}

// In float32 whatever the dtype of x: the next convolution rounds its result to bf16 once.
static at::Tensor Upsample2x(const at::Tensor& x) {
  return F::interpolate(x.to(at::kFloat), F::InterpolateFuncOptions()
                                              .scale_factor(std::vector<double>{2.0, 2.0})
                                              .mode(torch::kBilinear)
                                              .align_corners(true));
}

at::Tensor FeatureFusionImpl::forward(const at::Tensor& x0, const at::Tensor& x1) {
  at::Tensor out = x1.defined() ? x0 + resConfUnit1(x1) : x0;
  out = resConfUnit2(out);
  return LayerForward(*out_conv, Upsample2x(out));
}

DptAdapterImpl::DptAdapterImpl(const DptDims& d, int64_t num_channels, int64_t p)
    : dims(d), patch_size(p) {
  const auto& ld = d.layer_dims;
  const auto& dt = d.dim_tokens;
  act_postprocess = register_module("act_postprocess", nn::ModuleList());
  act_postprocess->push_back(
      nn::Sequential(Conv(dt[0], ld[0], 1),
                     nn::ConvTranspose2d(nn::ConvTranspose2dOptions(ld[0], ld[0], 4).stride(4))));
  act_postprocess->push_back(
      nn::Sequential(Conv(dt[1], ld[1], 1),
                     nn::ConvTranspose2d(nn::ConvTranspose2dOptions(ld[1], ld[1], 2).stride(2))));
  act_postprocess->push_back(nn::Sequential(Conv(dt[2], ld[2], 1)));
  act_postprocess->push_back(nn::Sequential(Conv(dt[3], ld[3], 1), Conv(ld[3], ld[3], 3, 2, 1)));

  // Upstream also registers layer{k}_rn as scratch.layer_rn.{k-1}: one module, two names; we keep
  // the layer{k}_rn names and the weight loader maps the other spelling onto them.
  scratch = register_module("scratch", std::make_shared<nn::Module>());
  for (int k = 0; k < 4; ++k) {
    layer_rn.push_back(scratch->register_module("layer" + std::to_string(k + 1) + "_rn",
                                                Conv(ld[k], d.feature_dim, 3, 1, 1, false)));
  }
  for (int k = 0; k < 4; ++k) {
    refinenet.push_back(scratch->register_module("refinenet" + std::to_string(k + 1),
                                                 FeatureFusion(d.feature_dim)));
  }
  head = register_module("head", nn::Sequential(Conv(d.feature_dim, d.feature_dim / 2, 3, 1, 1),
                                                nn::Functional(Upsample2x),
                                                Conv(d.feature_dim / 2, d.last_dim, 3, 1, 1),
                                                nn::ReLU(), Conv(d.last_dim, num_channels, 1)));
}

at::Tensor DptAdapterImpl::forward(const LayerTokens& tokens, int64_t H, int64_t W) {
  const int64_t nh = H / patch_size, nw = W / patch_size;
  std::array<at::Tensor, 4> layers;
  for (int k = 0; k < 4; ++k) {
    const at::Tensor& t = tokens.at(dims.hooks[k]);  // [B, N, C]
    at::Tensor grid = t.transpose(1, 2).reshape({t.size(0), t.size(2), nh, nw});
    layers[k] =
        LayerForward(*layer_rn[k], RunLayers(*act_postprocess[k]->as<nn::Sequential>(), grid));
  }
  // refinenet4's output is cropped to layer 3's size (DPTOutputAdapter_fix), for odd token grids.
  at::Tensor path = refinenet[3](layers[3]);
  path = path.slice(2, 0, layers[2].size(2)).slice(3, 0, layers[2].size(3));
  path = refinenet[2](path, layers[2]);
  path = refinenet[1](path, layers[1]);
  path = refinenet[0](path, layers[0]);
  // The raw output in float32 for the post-processing (exp of depth and confidence).
  return RunLayers(*head, path).to(at::kFloat);
}

DptHeadImpl::DptHeadImpl(const ModelConfig& c) {
  const int64_t channels = 3 + (c.has_conf() ? 1 : 0);
  dpt = register_module("dpt", DptAdapter(c.dpt, channels, c.patch_size));
  if (c.local_feat_dim > 0) {
    const int64_t idim = c.enc_embed_dim + c.dec_embed_dim;
    const int64_t out = (c.local_feat_dim + (c.two_confs ? 1 : 0)) * c.patch_size * c.patch_size;
    head_local_features =
        register_module("head_local_features", Mlp(idim, c.hidden_dim_factor * idim, out));
  }
}

at::Tensor DptHeadImpl::forward_raw(const LayerTokens& tokens, int64_t H, int64_t W) {
  return dpt(tokens, H, W);
}

std::shared_ptr<HeadImpl> MakeHead(const ModelConfig& config) {
  if (config.is_dpt()) return std::make_shared<DptHeadImpl>(config);
  return std::make_shared<LinearHeadImpl>(config);
}

}  // namespace test3r::model
