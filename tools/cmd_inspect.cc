// test3r inspect: a checkpoint's architecture, parameter counts and dtype.

#include <iostream>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/model/weights.h"
#include "test3r/ttt/tuner.h"

namespace test3r::cli {
namespace {

struct InspectArgs {
  ModelSource source;
  int64_t prompt_length = ttt::TuneOptions().prompt_length;
};

void RunInspect(const InspectArgs& a) {
  if (a.source.weights.empty()) {
    // The checkpoint as stored is described, not a placement.
    model::Dust3r net = MakeModel(a.source, model::RuntimeOptions::Fp32());
    std::cout << model::DescribeModel(net, "F32 (random init)", a.prompt_length);
    return;
  }
  const model::Checkpoint ck = model::ReadCheckpoint(a.source.weights);
  model::Dust3r net = model::BuildModel(ck);
  std::cout << "weights:      " << ck.weights_path << "\n"
            << model::DescribeModel(net, ck.dtype, a.prompt_length);
}

}  // namespace

void RegisterInspect(CLI::App& app) {
  auto args = std::make_shared<InspectArgs>();
  CLI::App* cmd = app.add_subcommand(
      "inspect", "print a checkpoint's architecture, parameter counts and dtype");
  AddModelFlags(*cmd, &args->source);
  AddOptions(*cmd, {OptionSpec{"prompt-length", &args->prompt_length,
                               "prompt tokens per layer shown in the count"}
                        .Range(0, model::kMaxPromptLength)});
  cmd->callback([args] { RunInspect(*args); });
}

}  // namespace test3r::cli
