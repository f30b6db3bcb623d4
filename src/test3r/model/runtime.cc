#include "test3r/model/runtime.h"

#include <torch/torch.h>

#include <thread>

#include "test3r/util/error.h"

namespace test3r::model {

c10::Device ResolveDevice(const RuntimeOptions& o) {
  if (o.device == "cpu") return c10::Device(c10::kCPU);
  if (o.device == "cuda" || o.device.rfind("cuda:", 0) == 0) {
    if (!torch::cuda::is_available()) {
      FailOption("device", o.device, "this LibTorch build has no CUDA or no GPU is visible");
    }
    return c10::Device(o.device);
  }
  FailOption("device", o.device, "expected cpu or cuda");
}

at::ScalarType ResolveDtype(const RuntimeOptions& o) {
  if (o.dtype == "fp32") return torch::kFloat32;
  if (o.dtype == "bf16") return torch::kBFloat16;
  if (o.dtype == "fp16") {
    if (ResolveDevice(o).is_cpu()) {
      FailOption("dtype", o.dtype,
                 "fp16 is not available on CPU (LibTorch has no CPU half kernels); use bf16 or "
                 "fp32");
    }
    return torch::kFloat16;
  }
  FailOption("dtype", o.dtype, "expected fp32, bf16 or fp16");
}

void ApplyThreads(const RuntimeOptions& o) {
  if (o.threads < 0) FailOption("threads", o.threads, "must be >= 0");
  const int n = o.threads > 0 ? o.threads
                              : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  torch::set_num_threads(n);
}

void PlaceModel(Dust3r& model, const RuntimeOptions& o) {
  const c10::Device device = ResolveDevice(o);
  const at::ScalarType dtype = ResolveDtype(o);
  model->to(device, dtype);
  model->downstream_head1->to(torch::kFloat32);
  model->downstream_head2->to(torch::kFloat32);
}

c10::Device ModelDevice(Dust3r& model) {
  for (const auto& p : model->parameters()) return p.device();
  return c10::Device(c10::kCPU);
}

}  // namespace test3r::model
