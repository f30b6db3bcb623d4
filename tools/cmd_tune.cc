#include <torch/torch.h>

#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>

#include "commands.h"
#include "common.h"
#include "test3r/image/image.h"
#include "test3r/ttt/tuner.h"
#include "test3r/util/error.h"

namespace test3r::cli {

void AddTuneFlags(CLI::App& app, TuneFlags* f, const std::string& prefix) {
  ttt::TuneOptions& o = f->options;
  app.add_option("--" + prefix + "lr", o.lr,
                 "AdamW learning rate (paper: 7Scenes 1e-5, NRGBD 8e-5, DTU 4e-5, ETH3D 1e-5)")
      ->capture_default_str();
  app.add_option("--" + prefix + "epochs", o.epochs, "passes over the triplet set")
      ->capture_default_str();
  app.add_option("--" + prefix + "accum", o.accum,
                 "triplets per optimiser step (loss divided by it)")
      ->capture_default_str();
  app.add_option("--prompt-length", o.prompt_length, "prompt tokens per layer (Np)")
      ->capture_default_str();
  app.add_flag("--shallow", f->shallow, "Test3R-S: one prompt set before the first layer only");
  app.add_option("--prompt-order", f->order,
                 "paper, or official (the Test3R repository's insertion order)")
      ->capture_default_str();
  app.add_option("--max-triplets", o.triplets.max_triplets, "cap on (ref, src1, src2) triplets")
      ->capture_default_str();
  app.add_flag("--distinct-sources", o.triplets.distinct_sources,
               "drop triplets with src1 == src2");
  app.add_option("--" + prefix + "seed", o.triplets.seed, "seed of the triplet subset and shuffles")
      ->capture_default_str();
}

ttt::TuneOptions ResolveTuneFlags(const TuneFlags& f) {
  ttt::TuneOptions o = f.options;
  o.variant = f.shallow ? model::PromptVariant::kShallow : model::PromptVariant::kDeep;
  o.order = model::ParsePromptOrder(f.order);
  return o;
}

ttt::TuneResult RunTuning(model::Dust3r& net, const std::vector<at::Tensor>& images,
                          const ttt::TuneOptions& o) {
  std::optional<ProgressBar> bar;
  auto progress = [&](int done, int total, double loss) {
    if (!bar) bar.emplace("test-time training", total);
    std::ostringstream s;
    s << "loss " << std::setprecision(4) << loss;
    bar->Update(done, s.str());
  };
  ttt::TuneResult r = ttt::Tune(net, images, o, progress);
  if (bar) std::cerr << "\n";
  for (const auto& e : r.epochs) {
    std::cout << "epoch " << e.epoch + 1 << ": mean loss " << std::setprecision(5) << e.mean_loss
              << " over " << r.num_triplets << " triplets, " << e.steps << " steps\n";
  }
  if (o.report_consistency) {
    std::cout << "consistency |X1 - X2| over the triplet set: before " << std::setprecision(5)
              << r.consistency_before << ", after " << r.consistency_after << "\n";
  }
  return r;
}

decltype(recon::ReconstructHooks::before_inference) TuningHook(const ttt::TuneOptions& options,
                                                               ttt::TuneResult* result) {
  return [options, result](model::Dust3r& net, const std::vector<image::Image>& views) {
    const c10::Device device = model::ModelDevice(net);
    std::vector<at::Tensor> tensors;
    for (const auto& v : views) tensors.push_back(v.tensor.to(device));
    ttt::TuneResult r = RunTuning(net, tensors, options);
    if (result) *result = std::move(r);
  };
}

namespace {

struct TuneArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  TuneFlags tune;
  std::vector<std::string> images;
  std::string out;
  int size = 512;
};

void RunTune(const TuneArgs& a) {
  if (a.images.empty()) Fail("tune needs at least one image");
  if (a.size != 512 && a.size != 224) Fail("--size ", a.size, ": expected 512 or 224");
  const ttt::TuneOptions o = ResolveTuneFlags(a.tune);
  model::ApplyThreads(a.runtime);
  const c10::Device device = model::ResolveDevice(a.runtime);
  StageTimer timer;
  timer.Start("load");
  model::Dust3r net = MakeModel(a.source);
  model::PlaceModel(net, a.runtime);
  std::vector<at::Tensor> images;
  for (const auto& p : a.images) images.push_back(image::LoadImage(p, a.size).tensor.to(device));
  timer.Start("ttt");
  ttt::TuneResult r = RunTuning(net, images, o);
  timer.Start("save");
  model::SavePrompts(a.out, r.prompts);
  timer.Stop();
  std::cout << "wrote " << a.out << " (" << model::ToString(r.prompts.variant) << " prompts, "
            << r.prompts.tokens.size(0) << " x " << r.prompts.length() << " x "
            << r.prompts.tokens.size(2) << ")\n";
  timer.Print();
}

}  // namespace

void RegisterTune(CLI::App& app) {
  auto args = std::make_shared<TuneArgs>();
  CLI::App* cmd = app.add_subcommand(
      "tune", "Test3R: tune visual prompts on a scene's image triplets, save them");
  AddModelFlags(*cmd, &args->source);
  AddRuntimeFlags(*cmd, &args->runtime);
  AddTuneFlags(*cmd, &args->tune);
  cmd->add_option("images", args->images, "the scene's images")->required();
  cmd->add_option("--out", args->out, "prompt file to write (.safetensors)")->required();
  cmd->add_option("--size", args->size, "512 or 224")->capture_default_str();
  cmd->callback([args] { RunTune(*args); });
}

}  // namespace test3r::cli
