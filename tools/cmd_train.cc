// test3r train: supervised DUSt3R training on posed RGB-D scenes (e.g. from `test3r synth`).

#include <iostream>

#include "commands.h"
#include "output.h"
#include "runtime_flags.h"
#include "test3r/model/weights.h"
#include "test3r/train/trainer.h"
#include "test3r/util/error.h"

namespace test3r::cli {
namespace {

struct TrainArgs {
  train::TrainOptions options;
  std::string data;
  std::string dataset = "synthetic";
  std::string config;  // a fresh model of this architecture
  std::string init;    // or start from these weights (fine-tuning)
  uint64_t init_seed = 0;
  int size = 0;  // 0: the dataset images' width
  bool resume = false;
  model::RuntimeOptions runtime;
};

void RunTrain(TrainArgs& a) {
  if (a.config.empty() == a.init.empty()) Fail("train: give exactly one of --config and --init");
  model::ApplyThreads(a.runtime);
  eval::DatasetOptions data;
  data.root = a.data;
  data.split = "train";
  model::Dust3r net = a.init.empty()
                          ? model::RandomModel(model::ReadConfigFile(a.config), a.init_seed)
                          : model::LoadModel(a.init);
  const model::InputSize input = net->config().Input(a.size);
  data.size = input.size;
  data.patch_size = input.patch_size;
  std::cout << "loading " << a.dataset << " scenes from " << a.data << " at size " << data.size
            << "...\n";
  const train::PairSampler sampler(eval::ParseDatasetKind(a.dataset), data);
  std::cout << sampler.num_scenes() << " scenes, " << sampler.num_views() << " views, "
            << sampler.width() << "x" << sampler.height() << "; "
            << model::CountParameters(*net).total() << " parameters\n";
  model::PlaceModel(net, a.runtime);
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
  double tail = 0;
  const size_t n = std::min<size_t>(100, r.log.size());
  for (size_t i = r.log.size() - n; i < r.log.size(); ++i) tail += r.log[i].loss;
  std::cout << "trained steps " << r.first_step + 1 << ".." << o.steps << " in "
            << FormatSeconds(r.log.back().seconds) << "; mean loss of the last " << n << " steps "
            << tail / n << "\nwrote " << o.out_dir
            << "/{model.safetensors,config.json,loss.csv,loss.png}\n";
}

}  // namespace

void RegisterTrain(CLI::App& app) {
  auto args = std::make_shared<TrainArgs>();
  train::TrainOptions& o = args->options;
  CLI::App* cmd = app.add_subcommand(
      "train", "train (or fine-tune) a DUSt3R model on posed RGB-D scenes with DUSt3R's loss");
  cmd->add_option("--data", args->data, "dataset root (e.g. written by test3r synth)")->required();
  cmd->add_option("--dataset", args->dataset, "its layout: synthetic, 7scenes, nrgbd")
      ->capture_default_str();
  cmd->add_option("--config", args->config, "config.json of a fresh model");
  cmd->add_option("--init", args->init, "weights to fine-tune instead of --config");
  cmd->add_option("--init-seed", args->init_seed, "seed of the fresh model's initialisation")
      ->capture_default_str();
  cmd->add_option("--out", o.out_dir, "output directory (weights, loss.csv, loss.png)")->required();
  AddSizeFlag(*cmd, &args->size);
  cmd->add_option("--steps", o.steps, "optimiser steps")->capture_default_str();
  cmd->add_option("--batch", o.batch, "pairs per step")->capture_default_str();
  cmd->add_option("--lr", o.lr, "peak learning rate")->capture_default_str();
  cmd->add_option("--min-lr", o.min_lr, "final learning rate of the cosine")->capture_default_str();
  cmd->add_option("--warmup", o.warmup_steps, "linear warm-up steps")->capture_default_str();
  cmd->add_option("--weight-decay", o.weight_decay, "AdamW weight decay (matrices only)")
      ->capture_default_str();
  cmd->add_option("--alpha", o.alpha, "ConfLoss alpha")->capture_default_str();
  cmd->add_option("--seed", o.seed, "pair-sampling seed")->capture_default_str();
  cmd->add_option("--save-every", o.save_every, "steps between checkpoints")->capture_default_str();
  cmd->add_flag("--half", o.half_precision, "store the final weights as float16");
  cmd->add_flag("--resume", args->resume, "continue from the checkpoint in --out");
  AddRuntimeFlags(*cmd, &args->runtime);
  cmd->callback([args] { RunTrain(*args); });
}

}  // namespace test3r::cli
