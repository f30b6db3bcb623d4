// Global alignment on CUDA tensors: the optimiser gives the CPU's losses and cameras. Skipped,
// with the reason, where this LibTorch build has no CUDA or no GPU is visible
// (scripts/gpu_check.sh runs it on a GPU machine).

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "test3r/align/alignment_testing.h"

namespace test3r::align {
namespace {

using namespace test3r::align::testing;  // NOLINT

PairPredictions OnCuda(PairPredictions pairs) {
  for (auto* list : {&pairs.pts3d_i, &pairs.conf_i, &pairs.pts3d_j, &pairs.conf_j})
    for (at::Tensor& t : *list) t = t.cuda();
  return pairs;
}

TEST_F(GaFixture, CudaAlignmentMatchesTheCpu) {
  if (!torch::cuda::is_available())
    GTEST_SKIP() << "no CUDA device (torch::cuda::is_available() is false)";
  GlobalAlignOptions opt;
  opt.schedule = "cosine";
  opt.niter = 50;
  opt.pnp = RegistrationPnpSolver();
  const Scene cpu = GlobalAlign(GaInputs(f()), opt);
  const Scene gpu = GlobalAlign(OnCuda(GaInputs(f())), opt);
  EXPECT_NEAR(gpu.final_loss / cpu.final_loss, 1.0, 1e-3);
  const CameraErrors err = CompareCameras(gpu.poses_c2w.cpu(), cpu.poses_c2w);
  EXPECT_LT(err.max_rot_deg, 0.05);
  EXPECT_LT(MaxRelDiff(gpu.focals.cpu(), cpu.focals), 1e-3);
}

}  // namespace
}  // namespace test3r::align
