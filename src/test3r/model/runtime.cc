#include "test3r/model/runtime.h"

#include <torch/torch.h>

#include <filesystem>
#include <regex>
#include <thread>

#include "test3r/model/weights.h"
#include "test3r/util/cpu.h"
#include "test3r/util/error.h"

namespace test3r::model {

LibTorchInfo HostLibTorch() {
  const std::string config = at::show_config();
  auto find = [&config](const char* pattern, const std::string& otherwise) {
    std::smatch m;
    return std::regex_search(config, m, std::regex(pattern)) ? m[1].str() : otherwise;
  };
  LibTorchInfo info;
  info.version =
      find(R"(TORCH_VERSION=([0-9][^, \n]*))", std::to_string(TORCH_VERSION_MAJOR) + "." +
                                                   std::to_string(TORCH_VERSION_MINOR) + "." +
                                                   std::to_string(TORCH_VERSION_PATCH));
  info.blas = find(R"(BLAS_INFO=([^, \n]+))", "unknown");
  info.onednn = find(R"((?:MKL-DNN|oneDNN)[^\n]*?(v[0-9][0-9.]*))", "none");
  info.capability = find(R"(CPU capability usage: ([A-Za-z0-9_]+))", "default");
  const std::string cuda = find(R"(USE_CUDA=([A-Za-z0-9]+))", "OFF");
  info.cuda = cuda != "OFF" && cuda != "0";
  return info;
}

std::string DescribeLibTorch() {
  const LibTorchInfo t = HostLibTorch();
  return "LibTorch " + t.version + " (BLAS " + t.blas + ", oneDNN " + t.onednn + ", CPU kernels " +
         t.capability + (t.cuda ? ", CUDA build" : ", CPU-only build") + ")";
}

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
  if (o.dtype == "auto") {
    // bf16 matrix products run several times the fp32 rate only with native bf16; emulated, they
    // are slower than fp32.
    if (ResolveDevice(o).is_cuda()) return torch::kBFloat16;
    return HostCpu().NativeBf16() ? torch::kBFloat16 : torch::kFloat32;
  }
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
  FailOption("dtype", o.dtype, "expected auto, fp32, bf16 or fp16");
}

std::string DtypeName(const RuntimeOptions& o) {
  const at::ScalarType t = ResolveDtype(o);
  return t == torch::kFloat32 ? "fp32" : t == torch::kBFloat16 ? "bf16" : "fp16";
}

std::string DescribeRuntime(const RuntimeOptions& o) {
  std::string dtype = DtypeName(o);
  if (o.dtype == "auto") {
    if (ResolveDevice(o).is_cuda())
      dtype += " (auto: CUDA)";
    else
      dtype += " (auto: " + HostCpu().model +
               (HostCpu().NativeBf16() ? " has native bf16: " + HostCpu().Flags()
                                       : " has no native bf16") +
               ")";
  }
  return "device " + o.device + ", dtype " + dtype + ", " + std::to_string(at::get_num_threads()) +
         " threads";
}

void ApplyThreads(const RuntimeOptions& o) {
  CheckRangesOf(o, [](RuntimeOptions* r) { return RuntimeOptionTable(r); });
  const int n = o.threads > 0 ? o.threads
                              : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  torch::set_num_threads(n);
}

void PlaceModel(Dust3r& model, const RuntimeOptions& o) {
  const c10::Device device = ResolveDevice(o);
  const at::ScalarType dtype = ResolveDtype(o);
  model->to(device, torch::kFloat32);
  model->set_matmul_dtype(dtype);
}

c10::Device ModelDevice(Dust3r& model) {
  for (const auto& p : model->parameters()) return p.device();
  return c10::Device(c10::kCPU);
}

OptionTable RuntimeOptionTable(RuntimeOptions* o, bool with_dtype) {
  OptionTable t{{"device", &o->device, "cpu or cuda"}};
  if (with_dtype)
    t.push_back(
        {"dtype", &o->dtype,
         "auto (bf16 on CPUs with native bf16, AVX512-BF16 or AMX, and on CUDA; fp32 "
         "elsewhere), fp32, bf16 or fp16 (CUDA only) for the transformer blocks' matrix products"});
  t.push_back(OptionSpec{"threads", &o->threads, "LibTorch intra-op threads (0 = all cores)"}.Range(
      0, 1024));
  return t;
}

std::vector<std::string> ModelSource::Files() const {
  namespace fs = std::filesystem;
  std::vector<std::string> files;
  const fs::path w(weights);
  std::error_code ec;
  if (weights.empty()) {
    files = {random_init};
  } else if (fs::is_directory(w, ec)) {
    files = {(w / "model.safetensors").string(), (w / "config.json").string()};
  } else {  // a tensor file reads the config.json beside it
    const fs::path parent = w.parent_path().empty() ? "." : w.parent_path();
    files = {weights, (parent / "config.json").string()};
  }
  if (!prompts.empty()) files.push_back(prompts);
  return files;
}

std::string ModelSource::Label() const {
  if (weights.empty()) return "random-init";
  std::filesystem::path p(weights);
  if (p.filename() == "model.safetensors" || p.filename().empty()) p = p.parent_path();
  return p.stem().string();
}

std::string ModelSource::Description() const {
  return weights.empty() ? "random-init " + random_init + " seed " + std::to_string(seed) : weights;
}

Dust3r MakeModel(const ModelSource& s, const RuntimeOptions& runtime) {
  ApplyThreads(runtime);
  ResolveDevice(runtime);
  ResolveDtype(runtime);
  if (!s.weights.empty() && !s.random_init.empty())
    Fail("give the weights or a config for random weights, not both");
  Dust3r net{nullptr};
  if (!s.weights.empty())
    net = LoadModel(s.weights);
  else if (!s.random_init.empty())
    net = RandomModel(ReadConfigFile(s.random_init), s.seed);
  else
    Fail("no model: give the weights, or a config.json to build with random weights");
  PlaceModel(net, runtime);
  if (!s.prompts.empty())
    net->set_prompts(LoadPrompts(s.prompts, net->config().enc_depth, net->config().enc_embed_dim));
  return net;
}

}  // namespace test3r::model
