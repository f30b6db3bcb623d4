// test3r convert: any checkpoint the loader reads, written as model.safetensors + config.json.

#include <filesystem>
#include <iostream>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/model/weights.h"
#include "test3r/util/error.h"

namespace fs = std::filesystem;

namespace test3r::cli {
namespace {

struct ConvertArgs {
  std::string weights;
  std::string out;
  bool half = false;
  bool overwrite = false;
};

void RunConvert(const ConvertArgs& a) {
  for (const char* name : {"model.safetensors", "config.json"}) {
    if (fs::exists(fs::path(a.out) / name) && !a.overwrite)
      Fail("--out ", a.out, ": ", name, " exists: pass --overwrite to replace it");
  }
  const model::Checkpoint ck = model::ReadCheckpoint(a.weights);
  model::Dust3r net = model::BuildModel(ck);
  model::SaveModel(net, a.out, a.half);
  std::cout << "wrote " << (fs::path(a.out) / "model.safetensors").string() << " ("
            << (a.half ? "F16" : "F32") << ", from " << ck.weights_path << ", " << ck.dtype
            << ") and config.json\n";
}

}  // namespace

void RegisterConvert(CLI::App& app) {
  auto args = std::make_shared<ConvertArgs>();
  CLI::App* cmd = app.add_subcommand(
      "convert",
      "write a checkpoint (official .pth, safetensors, a train checkpoint folder) as "
      "model.safetensors + config.json");
  cmd->add_option("--weights", args->weights, "the checkpoint to read")->required();
  cmd->add_option("--out", args->out, "output directory")->required();
  cmd->add_flag("--half", args->half, "store float16 weights (half the size)");
  cmd->add_flag("--overwrite", args->overwrite, "replace an existing model in --out");
  cmd->callback([args] { RunConvert(*args); });
}

}  // namespace test3r::cli
