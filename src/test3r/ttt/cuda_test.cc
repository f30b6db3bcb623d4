// The CUDA paths of the network and of Test3R: the same computation on a GPU as on the CPU.
// Skipped, with the reason, where this LibTorch build has no CUDA or no GPU is visible
// (scripts/gpu_check.sh runs them on a GPU machine).

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <vector>

#include "test3r/model/model_testing.h"
#include "test3r/model/runtime.h"
#include "test3r/model/weights.h"
#include "test3r/ttt/tuner.h"

namespace test3r::ttt {
namespace {

#define TEST3R_REQUIRE_CUDA()                                                  \
  do {                                                                         \
    if (!torch::cuda::is_available())                                          \
      GTEST_SKIP() << "no CUDA device (torch::cuda::is_available() is false; " \
                   << model::DescribeLibTorch() << ")";                        \
  } while (0)

model::Dust3r ModelOn(const std::string& device, const std::string& head) {
  model::Dust3r net = model::RandomModel(model::TinyTestConfig(2, 2, head), 3);
  model::RuntimeOptions where = model::RuntimeOptions::Fp32();
  where.device = device;
  model::PlaceModel(net, where);
  return net;
}

double MaxRelDiff(const at::Tensor& a, const at::Tensor& b) {
  const at::Tensor b_cpu = b.to(torch::kCPU).to(torch::kDouble);
  return ((a.to(torch::kCPU).to(torch::kDouble) - b_cpu).abs().max() / b_cpu.abs().max())
      .item<double>();
}

TEST(Cuda, PairMatchesTheCpu) {
  TEST3R_REQUIRE_CUDA();
  for (const char* head : {"linear", "dpt"}) {
    model::Dust3r cpu = ModelOn("cpu", head), gpu = ModelOn("cuda", head);
    torch::NoGradGuard no_grad;
    const at::Tensor a = torch::rand({1, 3, 64, 96}) * 2 - 1,
                     b = torch::rand({1, 3, 64, 96}) * 2 - 1;
    const model::PairOutput on_cpu = cpu->forward(a, b);
    const model::PairOutput on_gpu = gpu->forward(a.cuda(), b.cuda());
    EXPECT_TRUE(on_gpu.view1.pts3d.is_cuda());
    // TF32 is off by default in LibTorch for matmul; float32 reductions still differ in order.
    EXPECT_LT(MaxRelDiff(on_gpu.view1.pts3d, on_cpu.view1.pts3d), 1e-4) << head;
    EXPECT_LT(MaxRelDiff(on_gpu.view2.pts3d, on_cpu.view2.pts3d), 1e-4) << head;
    EXPECT_LT(MaxRelDiff(on_gpu.view1.conf, on_cpu.view1.conf), 1e-4) << head;
  }
}

TEST(Cuda, Test3rTuningMatchesTheCpu) {
  TEST3R_REQUIRE_CUDA();
  model::Dust3r cpu = ModelOn("cpu", "linear"), gpu = ModelOn("cuda", "linear");
  std::vector<at::Tensor> images_cpu, images_gpu;
  torch::manual_seed(0);
  for (int i = 0; i < 3; ++i) {
    images_cpu.push_back(torch::rand({1, 3, 64, 64}) * 2 - 1);
    images_gpu.push_back(images_cpu.back().cuda());
  }
  TuneOptions o;
  o.prompt_length = 4;
  o.lr = 1e-3;
  const TuneResult on_cpu = Tune(cpu, images_cpu, o);
  const TuneResult on_gpu = Tune(gpu, images_gpu, o);
  ASSERT_EQ(on_cpu.losses.size(), on_gpu.losses.size());
  for (size_t i = 0; i < on_cpu.losses.size(); ++i)
    EXPECT_NEAR(on_gpu.losses[i] / on_cpu.losses[i], 1.0, 1e-3) << "triplet " << i;
  EXPECT_NEAR(on_gpu.consistency_after / on_cpu.consistency_after, 1.0, 1e-3);
}

}  // namespace
}  // namespace test3r::ttt
