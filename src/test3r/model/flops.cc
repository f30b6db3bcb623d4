#include "test3r/model/flops.h"

namespace test3r::model {

namespace {

double Tokens(const ModelConfig& c, int64_t H, int64_t W) {
  return static_cast<double>(H / c.patch_size) * static_cast<double>(W / c.patch_size);
}

double PatchEmbedFlops(const ModelConfig& c, int64_t H, int64_t W) {  // one image
  return 2 * Tokens(c, H, W) * 3 * c.patch_size * c.patch_size * c.enc_embed_dim;
}

double DecoderEmbedFlops(const ModelConfig& c, int64_t H, int64_t W) {  // one view
  return 2 * Tokens(c, H, W) * c.enc_embed_dim * c.dec_embed_dim;
}

// q k^T and p v of one pair: self-attention in the encoder (two images) and both decoders,
// cross-attention in both decoders.
double PairAttentionFlops(const ModelConfig& c, int64_t H, int64_t W) {
  const double n = Tokens(c, H, W);
  return 2 * c.enc_depth * 4 * n * n * c.enc_embed_dim +
         2 * c.dec_depth * 2 * 4 * n * n * c.dec_embed_dim;
}

}  // namespace

double EncoderFlops(const ModelConfig& c, int64_t H, int64_t W) {
  const double n = Tokens(c, H, W);
  const double d = c.enc_embed_dim, m = c.enc_mlp_dim();
  const double block = 2 * n * d * 3 * d + 4 * n * n * d + 2 * n * d * d + 4 * n * d * m;
  return PatchEmbedFlops(c, H, W) + c.enc_depth * block;
}

double DecoderFlops(const ModelConfig& c, int64_t H, int64_t W) {
  const double n = Tokens(c, H, W);
  const double d = c.dec_embed_dim, m = c.dec_mlp_dim();
  const double self_attn = 2 * n * d * 3 * d + 4 * n * n * d + 2 * n * d * d;
  const double cross_attn = 2 * n * d * d * 4 + 4 * n * n * d;
  const double block = self_attn + cross_attn + 4 * n * d * m;
  return 2 * (DecoderEmbedFlops(c, H, W) + c.dec_depth * block);
}

double HeadFlops(const ModelConfig& c, int64_t H, int64_t W) {
  const double h = static_cast<double>(H / c.patch_size), w = static_cast<double>(W / c.patch_size);
  const double channels = 3 + (c.has_conf() ? 1 : 0);
  if (!c.is_dpt()) return 2 * h * w * c.dec_embed_dim * channels * c.patch_size * c.patch_size;
  const auto& ld = c.dpt.layer_dims;
  const auto& dt = c.dpt.dim_tokens;
  const double f = c.dpt.feature_dim, last = c.dpt.last_dim;
  const double hw = h * w,
               hw4 = ((static_cast<int64_t>(h) + 1) / 2) * ((static_cast<int64_t>(w) + 1) / 2);
  double flops = 0;
  // act_postprocess: 1x1 projections, transposed convs, the stride-2 3x3.
  flops += 2 * hw * (dt[0] * ld[0] + dt[1] * ld[1] + dt[2] * ld[2] + dt[3] * ld[3]);
  flops += 2 * hw * ld[0] * ld[0] * 16 + 2 * hw * ld[1] * ld[1] * 4 + 2 * hw4 * ld[3] * ld[3] * 9;
  // layer_rn 3x3 convs at 4x, 2x, 1x, 1/2x the token grid.
  flops += 2 * 9 * f * (16 * hw * ld[0] + 4 * hw * ld[1] + hw * ld[2] + hw4 * ld[3]);
  // Fusion blocks: residual units (two 3x3 convs each) and the 1x1 after the 2x upsampling.
  const double rcu = 2 * 2 * 9 * f * f;
  flops += hw4 * rcu + 4 * hw4 * 2 * f * f;
  for (double r : {hw, 4 * hw, 16 * hw}) flops += 2 * r * rcu + 4 * r * 2 * f * f;
  // Output head at 8x then 16x.
  const double r8 = 64 * hw, r16 = 256 * hw;
  flops += 2 * 9 * r8 * f * (f / 2) + 2 * 9 * r16 * (f / 2) * last + 2 * r16 * last * channels;
  return flops;
}

double PairFlops(const ModelConfig& c, int64_t H, int64_t W) {
  return 2 * EncoderFlops(c, H, W) + DecoderFlops(c, H, W) + 2 * HeadFlops(c, H, W);
}

Bf16FlopShares Bf16PairFlopShares(const ModelConfig& c, int64_t H, int64_t W, bool heads) {
  const double pair = PairFlops(c, H, W);
  const double float32 = 2 * PatchEmbedFlops(c, H, W) + 2 * DecoderEmbedFlops(c, H, W) +
                         (heads ? 0.0 : 2 * HeadFlops(c, H, W));
  Bf16FlopShares s;
  s.bf16 = 1 - float32 / pair;
  s.attention = PairAttentionFlops(c, H, W) / pair;
  return s;
}

}  // namespace test3r::model
