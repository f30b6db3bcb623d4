// test3r tune: Test3R's test-time prompt tuning on a scene's images; the prompts go to a file.

#include <iostream>
#include <memory>

#include "commands.h"
#include "output.h"
#include "runtime_flags.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/util/fs.h"
#include "test3r/util/overwrite_guard.h"

namespace test3r::cli {
namespace {

struct TuneArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  ttt::TuneRequest tune;
  std::vector<std::string> images;
  std::string out;
  int size = 0;
};

void RunTune(const TuneArgs& a) {
  const ttt::TuneOptions o = a.tune.Resolve();
  CheckOutputFile(a.out, "--out");
  std::vector<std::string> inputs = a.source.Files();
  inputs.insert(inputs.end(), a.images.begin(), a.images.end());
  CheckNotAnInput(a.out, inputs, "--out");
  const Stopwatch load_time;
  model::Dust3r net = MakeModel(a.source, a.runtime);
  std::cout << "runtime: " << model::DescribeRuntime(a.runtime) << "\n";
  std::vector<at::Tensor> images;
  for (const auto& im : recon::LoadImages(a.images, recon::NetworkInput(net->config(), a.size)))
    images.push_back(im.tensor.to(model::ModelDevice(net)));
  const double load = load_time.Seconds();
  const Stopwatch tune_time;
  std::optional<ProgressBar> bar;
  const ttt::TuneResult r = ttt::Tune(net, images, o, TuningProgress(&bar));
  EndBar(&bar);
  std::cout << ttt::DescribeTuning(r, o);
  const double tuning = tune_time.Seconds();
  const Stopwatch save_time;
  model::SavePrompts(a.out, r.prompts);
  std::cout << "wrote " << a.out << " (" << model::ToString(r.prompts.variant) << " prompts, "
            << r.prompts.tokens.size(0) << " x " << r.prompts.length() << " x "
            << r.prompts.tokens.size(2) << ")\n"
            << FormatStages({{"load", load}, {"ttt", tuning}, {"save", save_time.Seconds()}});
}

}  // namespace

void RegisterTune(CLI::App& app) {
  auto args = std::make_shared<TuneArgs>();
  CLI::App* cmd = app.add_subcommand(
      "tune", "Test3R: tune visual prompts on a scene's image triplets, save them");
  AddModelFlags(*cmd, &args->source, &args->runtime);
  AddOptions(*cmd, ttt::TuneOptionTable(&args->tune));
  cmd->add_option("images", args->images, "the scene's images")->required();
  cmd->add_option("--out", args->out, "prompt file to write (.safetensors)")->required();
  AddOptions(*cmd, {model::SizeOption(&args->size)});
  cmd->callback([args] { RunTune(*args); });
}

}  // namespace test3r::cli
