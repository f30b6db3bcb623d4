#include "runtime_flags.h"

#include <filesystem>
#include <map>

#include "test3r/model/weights.h"
#include "test3r/util/error.h"

namespace test3r::cli {

namespace {
std::map<const CLI::App*, std::map<std::string, std::string>>& OptionFlags() {
  static std::map<const CLI::App*, std::map<std::string, std::string>> flags;
  return flags;
}
}  // namespace

void MapOption(const CLI::App& app, const std::string& option, const std::string& flag) {
  OptionFlags()[&app][option] = flag;
}

std::string FlagFor(const CLI::App& root, const std::string& option) {
  for (const CLI::App* app : root.get_subcommands()) {
    const auto& flags = OptionFlags()[app];
    const auto it = flags.find(option);
    if (it != flags.end()) return it->second;
  }
  return option;
}

void AddRuntimeFlags(CLI::App& app, model::RuntimeOptions* o, bool with_dtype) {
  app.add_option("--device", o->device, "cpu or cuda")->capture_default_str();
  if (with_dtype) {
    app.add_option("--dtype", o->dtype, "fp32, bf16 or fp16 (fp16: CUDA only) for the transformer")
        ->capture_default_str();
  }
  app.add_option("--threads", o->threads, "LibTorch intra-op threads (0 = all cores)")
      ->capture_default_str();
  for (const char* name : {"device", "dtype", "threads"})
    MapOption(app, name, "--" + std::string(name));
}

void AddSizeFlag(CLI::App& app, int* size) {
  app.add_option("--size", *size,
                 "network input: 0 = the model's own (the long side of its img_size); 224 = "
                 "upstream's square crop; else the long side, a multiple of the patch size")
      ->capture_default_str();
  MapOption(app, "size", "--size");
}

void AddModelFlags(CLI::App& app, ModelSource* s, bool allow_random) {
  auto* w = app.add_option(
      "--weights", s->weights,
      "model directory (model.safetensors + config.json), .safetensors file, or official .pth");
  if (allow_random) {
    auto* r = app.add_option("--random-init", s->random_init,
                             "build this config.json architecture with random weights");
    app.add_option("--init-seed", s->seed, "seed of --random-init")->capture_default_str();
    w->excludes(r);
  } else {
    w->required();
  }
}

std::vector<std::string> ModelSource::Files() const {
  namespace fs = std::filesystem;
  if (weights.empty()) return {random_init};
  const fs::path w(weights);
  std::error_code ec;
  if (fs::is_directory(w, ec))
    return {(w / "model.safetensors").string(), (w / "config.json").string()};
  // A tensor file reads the config.json beside it.
  const fs::path parent = w.parent_path().empty() ? "." : w.parent_path();
  return {weights, (parent / "config.json").string()};
}

model::Dust3r MakeModel(const ModelSource& s, const model::RuntimeOptions& runtime) {
  model::ApplyThreads(runtime);
  model::ResolveDevice(runtime);
  model::ResolveDtype(runtime);
  model::Dust3r net{nullptr};
  if (!s.weights.empty()) {
    net = model::LoadModel(s.weights);
  } else if (!s.random_init.empty()) {
    net = model::RandomModel(model::ReadConfigFile(s.random_init), s.seed);
  } else {
    Fail("give --weights PATH or --random-init CONFIG.json");
  }
  model::PlaceModel(net, runtime);
  return net;
}

}  // namespace test3r::cli
