#include "test3r/model/dust3r.h"

#include <torch/torch.h>

#include <set>

#include "test3r/util/error.h"

namespace test3r::model {

namespace nn = torch::nn;

PatchEmbedImpl::PatchEmbedImpl(int64_t p, int64_t dim) : patch_size(p) {
  proj = register_module("proj", nn::Conv2d(nn::Conv2dOptions(3, dim, p).stride(p)));
}

at::Tensor PatchEmbedImpl::forward(const at::Tensor& images) {
  return proj(images).flatten(2).transpose(1, 2);
}

static nn::LayerNorm Norm(int64_t dim) {
  return nn::LayerNorm(nn::LayerNormOptions({dim}).eps(1e-6));
}

Dust3rImpl::Dust3rImpl(const ModelConfig& c) : config_(c) {
  patch_embed = register_module("patch_embed", PatchEmbed(c.patch_size, c.enc_embed_dim));
  enc_blocks = register_module("enc_blocks", nn::ModuleList());
  for (int i = 0; i < c.enc_depth; ++i)
    enc_blocks->push_back(Block(c.enc_embed_dim, c.enc_num_heads, c.enc_mlp_dim()));
  enc_norm = register_module("enc_norm", Norm(c.enc_embed_dim));
  mask_token = register_parameter("mask_token", torch::zeros({1, 1, c.dec_embed_dim}));
  decoder_embed = register_module("decoder_embed", nn::Linear(c.enc_embed_dim, c.dec_embed_dim));
  dec_blocks = register_module("dec_blocks", nn::ModuleList());
  dec_blocks2 = register_module("dec_blocks2", nn::ModuleList());
  for (int i = 0; i < c.dec_depth; ++i) {
    dec_blocks->push_back(
        DecoderBlock(c.dec_embed_dim, c.dec_num_heads, c.dec_mlp_dim(), c.norm_im2_in_dec));
    dec_blocks2->push_back(
        DecoderBlock(c.dec_embed_dim, c.dec_num_heads, c.dec_mlp_dim(), c.norm_im2_in_dec));
  }
  dec_norm = register_module("dec_norm", Norm(c.dec_embed_dim));
  downstream_head1 = register_module("downstream_head1", MakeHead(c));
  downstream_head2 = register_module("downstream_head2", MakeHead(c));
}

at::Tensor Dust3rImpl::GridPositions(int64_t batch, int64_t h, int64_t w,
                                     const at::Device& device) {
  auto opts = torch::TensorOptions().dtype(torch::kLong).device(device);
  at::Tensor y = torch::arange(h, opts).view({h, 1}).expand({h, w});
  at::Tensor x = torch::arange(w, opts).view({1, w}).expand({h, w});
  return torch::stack({y, x}, -1).reshape({1, h * w, 2}).expand({batch, h * w, 2}).contiguous();
}

Encoded Dust3rImpl::encode(const at::Tensor& images, bool keep_patch_embed) {
  const int64_t p = config_.patch_size;
  const int64_t H = images.size(2), W = images.size(3);
  if (H % p != 0 || W % p != 0)
    Fail("image size ", H, "x", W, " is not a multiple of the patch size ", p);
  Encoded out;
  out.height = H;
  out.width = W;
  at::Tensor x = patch_embed(images.to(patch_embed->proj->weight.scalar_type()));
  if (keep_patch_embed) out.patch_embed = x;
  out.positions = GridPositions(images.size(0), H / p, W / p, images.device());
  if (prompts_.active()) {
    out.tokens = EncodeWithPrompts(x, out.positions);
    return out;
  }
  const int64_t head_dim = config_.enc_embed_dim / config_.enc_num_heads;
  RopeTables rope = MakeRopeTables(out.positions, head_dim, config_.rope_freq(), MatmulDtype());
  for (const auto& module : *enc_blocks) {
    auto blk = std::dynamic_pointer_cast<BlockImpl>(module);
    x = RunSegment(
        [blk, rope](const std::vector<at::Tensor>& in) {
          return std::vector<at::Tensor>{blk->forward(in[0], rope)};
        },
        {x})[0];
  }
  out.tokens = enc_norm(x);
  return out;
}

at::Tensor Dust3rImpl::EncodeWithPrompts(const at::Tensor& patches, const at::Tensor& positions) {
  const at::Tensor P = prompts_.tokens.to(patches.device(), patches.scalar_type());
  const int64_t B = patches.size(0), Np = P.size(1), D = P.size(2);
  const int64_t depth = config_.enc_depth;
  const bool deep = prompts_.variant == PromptVariant::kDeep;
  const bool official = prompts_.order == PromptOrder::kOfficial;
  // Replaces the prompt slots (out of place, so autograd reaches every P[i]).
  auto with_prompt = [B, Np, D](const at::Tensor& x, const at::Tensor& P, int64_t i) {
    return torch::cat({P[i].unsqueeze(0).expand({B, Np, D}), x.slice(1, Np)}, 1);
  };
  at::Tensor enc_pos =
      torch::cat({torch::zeros({B, Np, 2}, positions.options()), positions + 1}, 1);
  const int64_t head_dim = config_.enc_embed_dim / config_.enc_num_heads;
  RopeTables rope = MakeRopeTables(enc_pos, head_dim, config_.rope_freq(), MatmulDtype());
  at::Tensor x = torch::cat({P[0].unsqueeze(0).expand({B, Np, D}), patches}, 1);
  for (int64_t i = 0; i < depth; ++i) {
    auto blk = std::dynamic_pointer_cast<BlockImpl>(enc_blocks[i]);
    // P is an input, not a capture, so that a checkpointed block passes its gradient on.
    auto block = [=](const std::vector<at::Tensor>& in) {
      at::Tensor y = in[0];
      if (deep && !official && i > 0) y = with_prompt(y, in[1], i);
      y = blk->forward(y, rope);
      if (deep && official && i > 0 && i < depth - 1) y = with_prompt(y, in[1], i);
      return std::vector<at::Tensor>{y};
    };
    x = RunSegment(block, {x, P})[0];
  }
  return enc_norm(x).slice(1, Np);
}

Decoded Dust3rImpl::decode(const Encoded& e1, const Encoded& e2) {
  const int64_t head_dim = config_.dec_embed_dim / config_.dec_num_heads;
  RopeTables rope1 = MakeRopeTables(e1.positions, head_dim, config_.rope_freq(), MatmulDtype());
  const bool same_grid = e1.height == e2.height && e1.width == e2.width;
  RopeTables rope2 =
      same_grid ? rope1
                : MakeRopeTables(e2.positions, head_dim, config_.rope_freq(), MatmulDtype());
  Decoded out;
  out.view1.push_back(e1.tokens);
  out.view2.push_back(e2.tokens);
  at::Tensor f1 = decoder_embed(e1.tokens);
  at::Tensor f2 = decoder_embed(e2.tokens);
  for (int i = 0; i < config_.dec_depth; ++i) {
    auto blk1 = std::dynamic_pointer_cast<DecoderBlockImpl>(dec_blocks[i]);
    auto blk2 = std::dynamic_pointer_cast<DecoderBlockImpl>(dec_blocks2[i]);
    // Both decoders' blocks of one depth: each cross-attends to the other's previous tokens.
    auto blocks = [=](const std::vector<at::Tensor>& in) {
      return std::vector<at::Tensor>{blk1->forward(in[0], in[1], rope1, rope2),
                                     blk2->forward(in[1], in[0], rope2, rope1)};
    };
    std::vector<at::Tensor> next = RunSegment(blocks, {f1, f2});
    f1 = next[0];
    f2 = next[1];
    out.view1.push_back(f1);
    out.view2.push_back(f2);
  }
  out.view1.back() = dec_norm(out.view1.back());
  out.view2.back() = dec_norm(out.view2.back());
  return out;
}

HeadOutput Dust3rImpl::head(int which, const LayerTokens& tokens, int64_t H, int64_t W) {
  std::shared_ptr<HeadImpl> h = which == 1 ? downstream_head1 : downstream_head2;
  auto run_head = [h, H, W](const std::vector<at::Tensor>& in) {
    // Float32 tokens; under bf16 each layer rounds its own input (heads.h, LayerForward).
    LayerTokens f32;
    f32.reserve(in.size());
    for (const auto& t : in) f32.push_back(t.to(torch::kFloat32));
    return std::vector<at::Tensor>{h->forward_raw(f32, H, W)};
  };
  at::Tensor raw;
  const int64_t batch = tokens.front().size(0);
  if (Recomputing() && batch > 1) {
    // One segment per view: the head's full-resolution activations are the largest of the
    // network, and only one view's are alive during its backward.
    std::vector<at::Tensor> parts;
    for (int64_t b = 0; b < batch; ++b) {
      LayerTokens one;
      for (const auto& t : tokens) one.push_back(t.narrow(0, b, 1));
      parts.push_back(RunSegment(run_head, one)[0]);
    }
    raw = torch::cat(parts);
  } else {
    raw = RunSegment(run_head, tokens)[0];
  }
  HeadOutput out = PostProcess(raw, config_);
  out.raw = raw;
  return out;
}

void Dust3rImpl::set_checkpointing(bool on) {
  if (on) {
    for (const auto& p : parameters(true)) {
      if (p.requires_grad())
        Fail("activation checkpointing needs frozen weights (it passes gradients to inputs only)");
    }
  }
  checkpointing_ = on;
}

void Dust3rImpl::set_matmul_dtype(at::ScalarType dtype, bool heads) {
  // The two embeddings stay float32 with the LayerNorms: they are 0.3 % of the products of the
  // 512-dpt model, and in bf16 they would round the input image and the encoder's output.
  for (const nn::Module* part : std::initializer_list<const nn::Module*>{
           enc_blocks.get(), dec_blocks.get(), dec_blocks2.get()}) {
    for (const auto& m : part->modules(true)) {
      if (auto* linear = m->as<nn::Linear>()) linear->to(dtype);
    }
  }
  // The heads' layers, a fifth of the 512-dpt pair, only when asked and only in bf16: their
  // bf16 operands add up to 0.5 % to the random 512-dpt network's median pointmap error
  // (docs/performance.md), and fp16 would risk the range of their full-resolution activations
  // (upstream runs them in float32).
  const at::ScalarType head_dtype = heads && dtype == at::kBFloat16 ? dtype : at::kFloat;
  for (const auto& head : {downstream_head1, downstream_head2}) {
    for (const auto& m : head->modules(true)) {
      if (m->as<nn::Linear>() || m->as<nn::Conv2d>() || m->as<nn::ConvTranspose2d>())
        m->to(head_dtype);
    }
  }
}

at::ScalarType Dust3rImpl::MatmulDtype() const {
  return enc_blocks->ptr<BlockImpl>(0)->attn->qkv->weight.scalar_type();
}

bool Dust3rImpl::Recomputing() const { return checkpointing_ && at::GradMode::is_enabled(); }

std::vector<at::Tensor> Dust3rImpl::RunSegment(const Segment& fn,
                                               const std::vector<at::Tensor>& inputs) {
  if (Recomputing()) return Checkpointed(fn, inputs);
  return fn(inputs);
}

Encoded Encoded::Slice(int64_t begin, int64_t end) const {
  return {tokens.slice(0, begin, end), positions.slice(0, begin, end), height, width, {}};
}

Encoded Encoded::Cat(const std::vector<Encoded>& parts) {
  if (parts.empty()) Fail("Encoded::Cat: no parts");
  if (parts.size() == 1) return parts[0];
  std::vector<at::Tensor> tokens, positions;
  for (const Encoded& e : parts) {
    if (e.height != parts[0].height || e.width != parts[0].width) {
      Fail("Encoded::Cat: token grids ", parts[0].height, "x", parts[0].width, " and ", e.height,
           "x", e.width, " differ");
    }
    tokens.push_back(e.tokens);
    positions.push_back(e.positions);
  }
  return {torch::cat(tokens), torch::cat(positions), parts[0].height, parts[0].width, {}};
}

PairOutput Dust3rImpl::forward(const at::Tensor& img1, const at::Tensor& img2) {
  Encoded e1, e2;
  if (img1.sizes() == img2.sizes()) {
    Encoded both = encode(torch::cat({img1, img2}, 0));
    const int64_t B = img1.size(0);
    e1 = both.Slice(0, B);
    e2 = both.Slice(B, 2 * B);
  } else {
    e1 = encode(img1);
    e2 = encode(img2);
  }
  Decoded d = decode(e1, e2);
  PairOutput out;
  out.view1 = head(1, d.view1, e1.height, e1.width);
  out.view2 = head(2, d.view2, e2.height, e2.width);
  return out;
}

ParameterCounts CountParameters(nn::Module& module) {
  ParameterCounts counts;
  std::set<const void*> seen;
  for (const auto& item : module.named_parameters(true)) {
    const at::Tensor& t = item.value();
    if (!seen.insert(t.data_ptr()).second) continue;
    const std::string& name = item.key();
    const int64_t n = t.numel();
    if (name.rfind("patch_embed.", 0) == 0)
      counts.patch_embed += n;
    else if (name.rfind("enc_", 0) == 0)
      counts.encoder += n;
    else if (name.rfind("dec", 0) == 0)
      counts.decoder += n;
    else if (name.rfind("downstream_head1.", 0) == 0)
      counts.head1 += n;
    else if (name.rfind("downstream_head2.", 0) == 0)
      counts.head2 += n;
    else
      counts.other += n;
  }
  return counts;
}

}  // namespace test3r::model
