// test3r inspect: a checkpoint's architecture, parameter counts and dtype.

#include <iomanip>
#include <iostream>
#include <sstream>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/model/weights.h"
#include "test3r/ttt/tuner.h"

namespace test3r::cli {

namespace {

std::string Millions(int64_t n) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(2) << n / 1e6 << "M";
  return s.str();
}

struct InspectArgs {
  ModelSource source;
  int64_t prompt_length = ttt::TuneOptions().prompt_length;
};

void RunInspect(const InspectArgs& a) {
  model::ModelConfig config;
  std::string dtype = "F32 (random init)";
  model::Dust3r net{nullptr};
  if (!a.source.weights.empty()) {
    model::Checkpoint ck = model::ReadCheckpoint(a.source.weights);
    config = ck.config;
    dtype = ck.dtype;
    std::cout << "weights:      " << ck.weights_path << "\n";
    net = model::BuildModel(ck);
  } else {
    net = MakeModel(a.source, model::RuntimeOptions());
    config = net->config();
  }
  const model::ParameterCounts c = model::CountParameters(*net);
  std::cout << "architecture: " << config.Summary() << "\n"
            << "depth mode:   " << config.depth_mode.mode
            << ", conf mode: " << (config.conf_mode ? config.conf_mode->mode : "none") << "\n"
            << "dtype:        " << dtype << "\n"
            << "parameters (aliased tensors counted once):\n"
            << "  patch embed " << std::setw(10) << Millions(c.patch_embed) << "\n"
            << "  encoder     " << std::setw(10) << Millions(c.encoder) << "\n"
            << "  decoders    " << std::setw(10) << Millions(c.decoder) << "\n"
            << "  head 1      " << std::setw(10) << Millions(c.head1) << "\n"
            << "  head 2      " << std::setw(10) << Millions(c.head2) << "\n"
            << "  other       " << std::setw(10) << Millions(c.other) << "  (mask token)\n"
            << "  total       " << std::setw(10) << Millions(c.total()) << "  (" << c.total()
            << ")\n";
  const int64_t deep = config.enc_depth * a.prompt_length * config.enc_embed_dim;
  const int64_t shallow = a.prompt_length * config.enc_embed_dim;
  std::cout << "Test3R prompts (Np = " << a.prompt_length
            << ", tuned at test time, not in the checkpoint):\n"
            << "  deep        " << std::setw(10) << Millions(deep) << "  (" << deep << ")\n"
            << "  shallow     " << std::setw(10) << Millions(shallow) << "  (" << shallow << ")\n";
}

}  // namespace

void RegisterInspect(CLI::App& app) {
  auto args = std::make_shared<InspectArgs>();
  CLI::App* cmd = app.add_subcommand(
      "inspect", "print a checkpoint's architecture, parameter counts and dtype");
  AddModelFlags(*cmd, &args->source);
  cmd->add_option("--prompt-length", args->prompt_length,
                  "prompt tokens per layer shown in the count")
      ->capture_default_str();
  cmd->callback([args] { RunInspect(*args); });
}

}  // namespace test3r::cli
