#include "test3r/model/runtime.h"

#include <dlfcn.h>
#include <link.h>
#include <sched.h>
#include <torch/torch.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <regex>
#include <string>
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

void SynchronizeDevice(const c10::Device& device) {
  if (device.is_cuda()) torch::cuda::synchronize();
}

at::ScalarType ResolveDtype(const RuntimeOptions& o) {
  if (o.dtype == "auto") {
    // bf16 matrix products run several times the fp32 rate only with native bf16; emulated, they
    // are slower than fp32.
    if (ResolveDevice(o).is_cuda()) return torch::kBFloat16;
    return HostCpu().NativeBf16() ? torch::kBFloat16 : torch::kFloat32;
  }
  if (o.dtype == "fp32") return torch::kFloat32;
  if (o.dtype == "bf16" || o.dtype == "bf16-all") return torch::kBFloat16;
  if (o.dtype == "fp16") {
    if (ResolveDevice(o).is_cpu()) {
      FailOption("dtype", o.dtype,
                 "fp16 is not available on CPU (LibTorch has no CPU half kernels); use bf16 or "
                 "fp32");
    }
    return torch::kFloat16;
  }
  FailOption("dtype", o.dtype, "expected auto, fp32, bf16, bf16-all or fp16");
}

std::string DtypeName(const RuntimeOptions& o) {
  const at::ScalarType t = ResolveDtype(o);
  if (o.dtype == "bf16-all") return o.dtype;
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

namespace {

// A process-wide thread count that a library other than LibTorch keeps: OpenMP's (LibTorch sets
// only its own copy's, and another library may bring another libgomp) and OpenBLAS's (its own
// pthread pool, sized at load time from OPENBLAS_NUM_THREADS or OMP_NUM_THREADS, which
// at::set_num_threads leaves alone). Looked up by name in every loaded shared object rather than
// linked, so a build whose BLAS or OpenMP lacks the function still links and runs.
struct ThreadSetting {
  const char* getter;
  const char* setter;
  bool like_libtorch;  // threads 0 sets it to LibTorch's count, not back to its own start
};
constexpr ThreadSetting kThreadSettings[] = {
    {"omp_get_max_threads", "omp_set_num_threads", true},
    {"openblas_get_num_threads", "openblas_set_num_threads", false}};

using SetThreads = void (*)(int);
using GetThreads = int (*)();

std::vector<std::string> LoadedObjects() {
  std::vector<std::string> names;
  dl_iterate_phdr(
      [](dl_phdr_info* info, size_t, void* out) {
        static_cast<std::vector<std::string>*>(out)->emplace_back(info->dlpi_name);
        return 0;
      },
      &names);
  return names;
}

// The count each setter (each copy of a library) had when this process first found it: the
// environment's.
std::map<SetThreads, int>& StartingCounts() {
  static std::map<SetThreads, int> counts;
  return counts;
}

struct LoadedSetter {
  SetThreads set;
  bool like_libtorch;
};

// The setters of the objects loaded now, each once (the executable's global scope finds the same
// functions as the libraries' own handles); found again on every call, so that a library loaded
// since (a Python import) is set too and one unloaded since is not called.
std::vector<LoadedSetter> LoadedSetters() {
  std::vector<LoadedSetter> setters;
  for (const std::string& name : LoadedObjects()) {  // dlopen only after dl_iterate_phdr's lock
    void* handle = dlopen(name.empty() ? nullptr : name.c_str(), RTLD_LAZY | RTLD_NOLOAD);
    if (handle == nullptr) continue;  // the vDSO
    for (const ThreadSetting& s : kThreadSettings) {
      auto set = reinterpret_cast<SetThreads>(dlsym(handle, s.setter));
      auto get = reinterpret_cast<GetThreads>(dlsym(handle, s.getter));
      const auto same = [set](const LoadedSetter& l) { return l.set == set; };
      if (set == nullptr || get == nullptr ||
          std::find_if(setters.begin(), setters.end(), same) != setters.end())
        continue;
      setters.push_back({set, s.like_libtorch});
      StartingCounts().emplace(set, get());
    }
    dlclose(handle);
  }
  return setters;
}

// threads 0: OMP_NUM_THREADS where it starts with a positive count (as PyTorch reads it), else one
// thread per core this process may run on. LibTorch 1.13's own default, half the cores on x86
// (it assumes two hardware threads per core), would halve the speed of a 2-core machine.
int EnvironmentThreads() {
  if (const char* env = std::getenv("OMP_NUM_THREADS")) {
    char* end = nullptr;
    const long n = std::strtol(env, &end, 10);
    if (end != env && n > 0 && n <= 1024) return static_cast<int>(n);
  }
  cpu_set_t cpus;
  if (sched_getaffinity(0, sizeof(cpus), &cpus) == 0) return std::max(1, CPU_COUNT(&cpus));
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

}  // namespace

void ApplyThreads(const RuntimeOptions& o) {
  CheckRangesOf(o, [](RuntimeOptions* r) { return RuntimeOptionTable(r); });
  static std::mutex mutex;
  const std::lock_guard<std::mutex> lock(mutex);
  const std::vector<LoadedSetter> setters = LoadedSetters();  // before LibTorch sets OpenMP's
  const int n = o.threads > 0 ? o.threads : EnvironmentThreads();
  at::set_num_threads(n);
  for (const LoadedSetter& s : setters)
    s.set(o.threads > 0 || s.like_libtorch ? n : StartingCounts().at(s.set));
  // No inter-op pool to set: nothing here forks LibTorch work (at::launch), and LibTorch allows
  // set_num_interop_threads once per process only.
}

int CurrentThreads() { return at::get_num_threads(); }

void PlaceModel(Dust3r& model, const RuntimeOptions& o) {
  const c10::Device device = ResolveDevice(o);
  const at::ScalarType dtype = ResolveDtype(o);
  model->to(device, torch::kFloat32);
  model->set_matmul_dtype(dtype, o.dtype == "bf16-all");
}

c10::Device ModelDevice(Dust3r& model) {
  for (const auto& p : model->parameters()) return p.device();
  return c10::Device(c10::kCPU);
}

OptionTable RuntimeOptionTable(RuntimeOptions* o, bool with_dtype) {
  OptionTable t{{"device", &o->device, "cpu or cuda"}};
  if (with_dtype)
    t.push_back({"dtype", &o->dtype,
                 "auto (bf16 on CPUs with native bf16, AVX512-BF16 or AMX, and on CUDA; fp32 "
                 "elsewhere), fp32, bf16, bf16-all (the heads' products in bf16 too) or fp16 "
                 "(CUDA only) for the transformer blocks' matrix products"});
  t.push_back(OptionSpec{"threads", &o->threads,
                         "threads of LibTorch, OpenMP and OpenBLAS, the same for every run (0 = "
                         "the environment's: OMP_NUM_THREADS, else one per core)"}
                  .Range(0, 1024));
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
