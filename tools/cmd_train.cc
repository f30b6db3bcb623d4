// test3r train: supervised DUSt3R training on posed RGB-D scenes (e.g. from `test3r synth`).

#include <iostream>

#include "commands.h"
#include "runtime_flags.h"
#include "test3r/model/weights.h"
#include "test3r/train/trainer.h"
#include "test3r/util/error.h"
#include "test3r/util/progress.h"

namespace test3r::cli {
namespace {

struct TrainArgs {
  train::TrainOptions options;
  std::string data;
  std::string dataset = "synthetic";
  std::string config;      // a fresh model of this architecture
  std::string init;        // or start from these weights (fine-tuning)
  std::string pretrained;  // with --config: the matching tensors of these weights (e.g. a backbone)
  uint64_t init_seed = 0;
  int size = 0;  // 0: the dataset images' width
  bool resume = false;
  model::RuntimeOptions runtime = model::RuntimeOptions::Fp32();
};

void RunTrain(TrainArgs& a) {
  if (a.config.empty() == a.init.empty()) Fail("train: give exactly one of --config and --init");
  if (!a.pretrained.empty() && a.config.empty())
    Fail("train: --pretrained fills a fresh --config model (--init loads a whole model)");
  model::ApplyThreads(a.runtime);
  model::ResolveDevice(a.runtime);  // a bad --device or --dtype fails before the data loads
  model::ResolveDtype(a.runtime);
  eval::DatasetOptions data;
  data.root = a.data;
  data.split = "train";
  model::Dust3r net = a.init.empty()
                          ? model::RandomModel(model::ReadConfigFile(a.config), a.init_seed)
                          : model::LoadModel(a.init);
  if (!a.pretrained.empty() && !a.resume) {
    const std::vector<std::string> fresh = model::LoadMatchingWeights(net, a.pretrained);
    std::cout << "initialised from " << a.pretrained << " except " << fresh.size()
              << " tensors that it lacks or shapes differently"
              << (fresh.empty() ? "" : " (" + fresh.front() + ", ...)") << "\n";
  }
  const model::InputSize input = net->config().Input(a.size);
  data.size = input.size;
  data.patch_size = input.patch_size;
  std::cout << "loading " << a.dataset << " scenes from " << a.data << " at size " << data.size
            << "...\n";
  const train::PairSampler sampler(eval::ParseDatasetKind(a.dataset), data);
  std::cout << sampler.num_scenes() << " scenes, " << sampler.num_views() << " views, "
            << sampler.width() << "x" << sampler.height() << "; "
            << model::CountParameters(*net).total() << " parameters\n";
  // The weights stay float32 (the master copy); --dtype bf16 is the compute dtype.
  model::RuntimeOptions master = a.runtime;
  master.dtype = "fp32";
  model::PlaceModel(net, master);
  a.options.compute_dtype = model::DtypeName(a.runtime);
  const train::TrainOptions& o = a.options;
  ProgressBar bar("train", o.steps);
  double running = 0;
  int count = 0;
  const train::TrainResult r =
      train::Train(net, sampler, o, a.resume, [&](const train::StepLog& s, int) {
        running += s.loss;
        ++count;
        char suffix[96];
        std::snprintf(suffix, sizeof(suffix), "loss %.4f (mean %.4f) lr %.2e", s.loss,
                      running / count, s.lr);
        bar.Update(s.step, suffix);
      });
  bar.Finish();
  std::cout << train::DescribeTraining(r, o);
}

}  // namespace

void RegisterTrain(CLI::App& app) {
  auto args = std::make_shared<TrainArgs>();
  CLI::App* cmd = app.add_subcommand(
      "train", "train (or fine-tune) a DUSt3R model on posed RGB-D scenes with DUSt3R's loss");
  AddOptions(
      *cmd,
      {OptionSpec{"data", &args->data, "dataset root (e.g. written by test3r synth)"}.Required(),
       {"dataset", &args->dataset, "its layout: synthetic, 7scenes, nrgbd"},
       {"config", &args->config, "config.json of a fresh model"},
       {"init", &args->init, "weights to fine-tune instead of --config"},
       {"pretrained", &args->pretrained,
        "with --config: start from the tensors of these weights whose names and shapes match "
        "(upstream's --pretrained, strict=False), e.g. a trained backbone under a new head"},
       OptionSpec{"init-seed", &args->init_seed, "seed of the fresh model's initialisation"}
           .AnyValue(),
       model::SizeOption(&args->size)});
  AddOptions(*cmd, train::TrainOptionTable(&args->options));
  AddOptions(*cmd, {{"resume", &args->resume, "continue from the checkpoint in --out"}});
  AddOptions(*cmd, model::RuntimeOptionTable(&args->runtime));
  cmd->callback([args] { RunTrain(*args); });
}

}  // namespace test3r::cli
