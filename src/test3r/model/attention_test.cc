#include "test3r/model/attention.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <string>
#include <vector>

#include "test3r/model/blocks.h"

namespace test3r::model {
namespace {

struct Shape {
  int64_t batch, heads, queries, keys, hd;
  std::string Name() const {
    return std::to_string(batch) + "x" + std::to_string(heads) + " heads, " +
           std::to_string(queries) + " queries, " + std::to_string(keys) + " keys, hd " +
           std::to_string(hd);
  }
};

// Self and cross attention, sizes that are not multiples of any tile (5, 197), more heads than
// cores, head dims from 4 to 128 (4 and 12 are padded to 8 and 16 inside).
const std::vector<Shape> kShapes = {
    {1, 1, 5, 5, 16},    {2, 3, 197, 197, 64}, {1, 2, 300, 77, 32},
    {2, 2, 5, 197, 16},  {3, 5, 64, 130, 64},  {1, 2, 49, 33, 4},
    {1, 1, 17, 300, 12}, {1, 1, 97, 61, 128},  {2, 1, 130, 129, 48},
};

const AttentionKernels kBothKernels[] = {AttentionKernels::kBest, AttentionKernels::kPortable};

const char* NameOf(AttentionKernels kernels) {
  return kernels == AttentionKernels::kBest ? "best kernels" : "portable kernels";
}

// [B, heads, L, hd] as the blocks make them: a permuted view of [B, L, heads, hd] tokens.
at::Tensor Tokens(const Shape& s, int64_t length) {
  return torch::randn({s.batch, length, s.heads, s.hd}).permute({0, 2, 1, 3});
}

double Scale(const Shape& s) { return 1.0 / std::sqrt(static_cast<double>(s.hd)); }

at::Tensor ReferenceScores(const at::Tensor& q, const at::Tensor& k, double scale) {
  return torch::matmul(q.to(torch::kFloat64), k.to(torch::kFloat64).transpose(-2, -1)) * scale;
}

at::Tensor Reference(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v, double scale) {
  return torch::matmul(ReferenceScores(q, k, scale).softmax(-1), v.to(torch::kFloat64));
}

double MaxAbs(const at::Tensor& t) { return t.abs().max().item<double>(); }

// float32: max |ours - float64 reference| <= 1e-5 of the reference's largest magnitude, for the
// output and the log-sum-exp.
TEST(FusedAttention, ForwardMatchesFloat64Reference) {
  torch::manual_seed(1);
  for (const Shape& s : kShapes) {
    const at::Tensor q = Tokens(s, s.queries), k = Tokens(s, s.keys), v = Tokens(s, s.keys);
    const at::Tensor expected = Reference(q, k, v, Scale(s));
    const at::Tensor expected_lse = ReferenceScores(q, k, Scale(s)).logsumexp(-1);
    for (AttentionKernels kernels : kBothKernels) {
      const FusedAttentionResult got = FusedAttentionForward(q, k, v, Scale(s), kernels);
      ASSERT_EQ(got.out.sizes(), expected.sizes());
      EXPECT_EQ(got.out.scalar_type(), torch::kFloat32);
      EXPECT_LE(MaxAbs(got.out - expected), 1e-5 * MaxAbs(expected))
          << s.Name() << ", " << NameOf(kernels);
      EXPECT_LE(MaxAbs(got.logsumexp - expected_lse), 1e-5 * MaxAbs(expected_lse))
          << s.Name() << ", " << NameOf(kernels);
    }
  }
}

// Large scores (|S| up to ~300: a peaked softmax, where the running maximum matters) and an empty
// query set. Float32 scores that large carry an absolute rounding error of ~1e-5, which the
// softmax turns into a relative error of the output: the bound is that of the unfused float32
// expression (matmul, softmax, matmul), with a factor 2 for a different summation order.
TEST(FusedAttention, PeakedScoresAndNoQueries) {
  torch::manual_seed(2);
  const Shape s{1, 2, 70, 300, 32};
  const at::Tensor q = Tokens(s, s.queries) * 8, k = Tokens(s, s.keys) * 8, v = Tokens(s, s.keys);
  const at::Tensor expected = Reference(q, k, v, Scale(s));
  const double unfused_error = MaxAbs(UnfusedAttention(q, k, v, Scale(s)) - expected);
  for (AttentionKernels kernels : kBothKernels) {
    EXPECT_LE(MaxAbs(FusedAttention(q, k, v, Scale(s), kernels) - expected),
              std::max(1e-5 * MaxAbs(expected), 2 * unfused_error))
        << NameOf(kernels) << ", unfused float32 error " << unfused_error;
  }
  const at::Tensor none = FusedAttention(q.narrow(2, 0, 0), k, v, Scale(s));
  EXPECT_EQ(none.sizes(), (std::vector<int64_t>{1, 2, 0, 32}));
}

// bf16 inputs: products in float32 on the bf16 values and one rounding, so every element is the
// float64 reference on the same values rounded to bf16 (half an ulp: at most 2^-8 relative), up
// to the float32 error.
TEST(FusedAttention, Bf16IsTheReferenceRoundedOnce) {
  torch::manual_seed(3);
  for (const Shape& s : kShapes) {
    const at::Tensor q = Tokens(s, s.queries).to(torch::kBFloat16),
                     k = Tokens(s, s.keys).to(torch::kBFloat16),
                     v = Tokens(s, s.keys).to(torch::kBFloat16);
    const at::Tensor expected = Reference(q, k, v, Scale(s));
    const at::Tensor got = FusedAttention(q, k, v, Scale(s));
    EXPECT_EQ(got.scalar_type(), torch::kBFloat16);
    const at::Tensor excess = (got.to(torch::kFloat64) - expected).abs() -
                              std::ldexp(1.0, -8) * expected.abs() - 1e-5 * MaxAbs(expected);
    EXPECT_LE(excess.max().item<double>(), 0.0) << s.Name();
  }
}

struct Grads {
  at::Tensor out;
  std::vector<at::Tensor> dqkv;
};

Grads GradientsOf(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v,
                  const at::Tensor& dout, bool reference, double scale,
                  AttentionKernels kernels = AttentionKernels::kBest) {
  const at::Tensor qg = q.detach().requires_grad_(), kg = k.detach().requires_grad_(),
                   vg = v.detach().requires_grad_();
  const at::Tensor out =
      reference ? Reference(qg, kg, vg, scale) : FusedAttention(qg, kg, vg, scale, kernels);
  return {out.detach(), torch::autograd::grad({out}, {qg, kg, vg}, {dout.to(out.scalar_type())})};
}

// float32 gradients (self and cross attention, several query tiles and key blocks) against
// autograd through the float64 expression: max error <= 1e-5 of each gradient's magnitude.
TEST(FusedAttention, GradientsMatchFloat64Autograd) {
  torch::manual_seed(4);
  for (const Shape& s : kShapes) {
    const at::Tensor q = Tokens(s, s.queries), k = Tokens(s, s.keys), v = Tokens(s, s.keys);
    const at::Tensor dout = torch::randn({s.batch, s.heads, s.queries, s.hd});
    const Grads expected = GradientsOf(q.to(torch::kFloat64), k.to(torch::kFloat64),
                                       v.to(torch::kFloat64), dout, true, Scale(s));
    for (AttentionKernels kernels : kBothKernels) {
      const Grads got = GradientsOf(q, k, v, dout, false, Scale(s), kernels);
      for (int i = 0; i < 3; ++i) {
        EXPECT_EQ(got.dqkv[i].scalar_type(), torch::kFloat32);
        ASSERT_EQ(got.dqkv[i].sizes(), expected.dqkv[i].sizes());
        EXPECT_LE(MaxAbs(got.dqkv[i] - expected.dqkv[i]), 1e-5 * MaxAbs(expected.dqkv[i]))
            << "input " << i << ", " << s.Name() << ", " << NameOf(kernels);
      }
    }
  }
}

// bf16 gradients: float32 arithmetic on the bf16 values (D = rowsum(dO * O) uses the bf16
// output, as FlashAttention does) and one rounding; relative norm error within 2^-8.
TEST(FusedAttention, Bf16GradientsWithinRounding) {
  torch::manual_seed(5);
  for (const Shape& s : {kShapes[1], kShapes[2], kShapes[3]}) {
    const at::Tensor q = Tokens(s, s.queries).to(torch::kBFloat16),
                     k = Tokens(s, s.keys).to(torch::kBFloat16),
                     v = Tokens(s, s.keys).to(torch::kBFloat16);
    const at::Tensor dout =
        torch::randn({s.batch, s.heads, s.queries, s.hd}).to(torch::kBFloat16).to(torch::kFloat64);
    const Grads expected = GradientsOf(q.to(torch::kFloat64), k.to(torch::kFloat64),
                                       v.to(torch::kFloat64), dout, true, Scale(s));
    const Grads got = GradientsOf(q, k, v, dout, false, Scale(s));
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(got.dqkv[i].scalar_type(), torch::kBFloat16);
      const double err =
          ((got.dqkv[i].to(torch::kFloat64) - expected.dqkv[i]).norm() / expected.dqkv[i].norm())
              .item<double>();
      EXPECT_LE(err, std::ldexp(1.0, -8)) << "input " << i << ", " << s.Name();
    }
  }
}

// The blocks take the fused kernel for CPU float32 and bf16, ATen for the rest.
TEST(FusedAttention, DispatchOfTheBlocks) {
  const at::Tensor f = torch::randn({1, 2, 9, 8});
  EXPECT_TRUE(UsesFusedAttention(f, f, f));
  const at::Tensor b = f.to(torch::kBFloat16);
  EXPECT_TRUE(UsesFusedAttention(b, b, b));
  const at::Tensor d = f.to(torch::kFloat64);
  EXPECT_FALSE(UsesFusedAttention(d, d, d));
  EXPECT_FALSE(UsesFusedAttention(f, b, b));
  EXPECT_LE(MaxAbs(ScaledDotProductAttention(d, d, d) - Reference(f, f, f, 1 / std::sqrt(8.0))),
            1e-6);  // float32 probabilities
}

}  // namespace
}  // namespace test3r::model
