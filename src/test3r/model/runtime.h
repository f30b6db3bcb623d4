#pragma once

// Where and in which precision the network runs.

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>

#include <string>

#include "test3r/model/dust3r.h"

namespace test3r::model {

struct RuntimeOptions {
  std::string device = "cpu";  // cpu | cuda
  std::string dtype =
      "fp32";       // fp32 | bf16 | fp16 (encoder and decoder; heads stay fp32 as upstream)
  int threads = 0;  // LibTorch intra-op threads; 0 = all cores
};

// Validates the options (cuda only when this LibTorch build has it; fp16 refused on CPU, since
// LibTorch 1.13 has no CPU half kernels) with a one-line Error naming the value.
c10::Device ResolveDevice(const RuntimeOptions& options);

// Where the model's weights are (CPU for a model without parameters).
c10::Device ModelDevice(Dust3r& model);
at::ScalarType ResolveDtype(const RuntimeOptions& options);
void ApplyThreads(const RuntimeOptions& options);

// Moves the model to the device and casts the transformer to the dtype (heads stay float32).
void PlaceModel(Dust3r& model, const RuntimeOptions& options);

}  // namespace test3r::model
