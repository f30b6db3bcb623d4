#pragma once

// Where and in which precision the network runs.

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>

#include <cstdint>
#include <string>
#include <vector>

#include "test3r/model/dust3r.h"
#include "test3r/util/options.h"

namespace test3r::model {

struct RuntimeOptions {
  std::string device = "cpu";  // cpu | cuda
  // auto | fp32 | bf16 | bf16-all | fp16: the matrix products of the encoder and decoder blocks
  // (bf16-all: also of the heads' layers); the residual streams, LayerNorm, softmax, embeddings
  // and the post-processing stay fp32 (Dust3r::set_matmul_dtype). auto: bf16 where
  // the CPU has native bf16 matrix kernels (AVX512-BF16 or AMX) and on CUDA, fp32 elsewhere.
  std::string dtype = "auto";
  // LibTorch's intra-op threads, OpenMP's and OpenBLAS's, all set to this (so that the same
  // inputs give the same bits whatever the environment says); 0 = the environment's, as PyTorch:
  // OMP_NUM_THREADS (OPENBLAS_NUM_THREADS for the BLAS), else one per core.
  int threads = 0;

  // train and demo state their figures in fp32: fp32 unless asked otherwise.
  static RuntimeOptions Fp32() {
    RuntimeOptions o;
    o.dtype = "fp32";
    return o;
  }
};

// Validates the options (cuda only when this LibTorch build has it; fp16 refused on CPU, since
// LibTorch 1.13 has no CPU half kernels) with a one-line Error naming the value.
c10::Device ResolveDevice(const RuntimeOptions& options);

// Waits for the device's queued work (CUDA); returns at once on the CPU. For timings.
void SynchronizeDevice(const c10::Device& device);

// Where the model's weights are (CPU for a model without parameters).
c10::Device ModelDevice(Dust3r& model);
at::ScalarType ResolveDtype(const RuntimeOptions& options);
// "fp32" / "bf16" / "bf16-all" / "fp16": what ResolveDtype gives (bf16-all: heads too).
std::string DtypeName(const RuntimeOptions& options);
// "device cpu, dtype fp32 (auto: AMD EPYC has no native bf16), 2 threads": what a command prints
// once the model is placed.
std::string DescribeRuntime(const RuntimeOptions& options);
// Sets every thread pool a run uses (process-wide) to options.threads, or back to what the
// process started with for 0.
void ApplyThreads(const RuntimeOptions& options);
// LibTorch's intra-op thread count now.
int CurrentThreads();

// The LibTorch this binary runs on, from its own build record (at::show_config()).
struct LibTorchInfo {
  std::string version;     // "2.16.0": the library's TORCH_VERSION (the headers' when absent)
  std::string blas;        // BLAS_INFO: "open" (OpenBLAS), "mkl", ...
  std::string onednn;      // "v3.14.1", or "none"
  std::string capability;  // the CPU kernels it dispatches to: "AVX2", "AVX512", ...
  bool cuda = false;       // built with CUDA (a GPU may still be absent)
};
LibTorchInfo HostLibTorch();
// "LibTorch 2.16.0 (BLAS mkl, oneDNN v3.14.1, CPU kernels AVX2, CUDA build)": what --version and
// bench print.
std::string DescribeLibTorch();

// device, dtype (unless the command has no dtype choice) and threads.
OptionTable RuntimeOptionTable(RuntimeOptions* options, bool with_dtype = true);

// Where a model comes from: a checkpoint (a folder with model.safetensors + config.json, a tensor
// file, or an official .pth), or a config.json built with random weights.
struct ModelSource {
  std::string weights;
  std::string random_init;
  uint64_t seed = 0;    // of random_init
  std::string prompts;  // Test3R prompts tuned earlier (a prompt file), set on the model
  // Every file loading the model may read: outputs must not be one of them (CheckNotAnInput).
  std::vector<std::string> Files() const;
  // "test3r_small" for models/test3r_small (or its model.safetensors); "random-init".
  std::string Label() const;
  // The weights' path, or "random-init CONFIG seed S".
  std::string Description() const;
};
// Checks the runtime options (threads, device, dtype), loads or builds the model, places it and
// sets the source's prompts.
Dust3r MakeModel(const ModelSource& source, const RuntimeOptions& runtime);

// Moves the model to the device and casts its products to the dtype (Dust3r::set_matmul_dtype).
void PlaceModel(Dust3r& model, const RuntimeOptions& options);

}  // namespace test3r::model
