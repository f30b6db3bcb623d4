#pragma once

// Supervised training of DUSt3R-architecture models (any size: also a fine-tuning tool for real
// checkpoints) with upstream's recipe: ConfLoss(Regr3D(L21, 'avg_dis'), alpha 0.2), AdamW
// (betas 0.9 / 0.95, weight decay on matrices only), linear warm-up then half-cycle cosine to
// min_lr, as dust3r/training.py with croco's adjust_learning_rate.
//
// Output directory:
//   model.safetensors, config.json   the latest weights (what `--weights DIR` loads)
//   loss.csv, loss.png               every step's loss and learning rate; the curve
//   checkpoint-<step>/               what --resume continues from: float32 weights, config.json,
//                                    optimizer.pt, trainer_state.json (step, sampler RNG),
//                                    loss.csv. Written under a temporary name and renamed into
//                                    place, so that it is whole or absent after a kill at any
//                                    moment; only the newest is kept.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "test3r/model/dust3r.h"
#include "test3r/train/pairs.h"
#include "test3r/util/options.h"

namespace test3r::train {

struct TrainOptions {
  int steps = 6000;
  int batch = 16;  // pairs per step
  double lr = 5e-4;
  double min_lr = 1e-6;
  int warmup_steps = 300;
  double weight_decay = 0.05;  // upstream train.py; not applied to biases and norms
  double beta1 = 0.9, beta2 = 0.95;
  double alpha = 0.2;           // ConfLoss
  uint64_t seed = 0;            // pair sampling
  int save_every = 500;         // steps between checkpoints (and always at the end)
  bool half_precision = false;  // store model.safetensors as F16 (the final save only)
  // fp32, or bf16: mixed precision. The model passed to Train stays float32 (the master weights,
  // the optimiser state and the loss); a bf16 working copy runs forward and backward, and its
  // gradients are cast back before each step.
  std::string compute_dtype = "fp32";
  std::string out_dir;

  // Learning rate at a (0-based) step.
  double LearningRate(int step) const;
};

// out (required), steps, batch, lr, min-lr, warmup, weight-decay, alpha, seed, save-every, half.
OptionTable TrainOptionTable(TrainOptions* options);

struct StepLog {
  int step = 0;  // 1-based
  double lr = 0, loss = 0, regr1 = 0, regr2 = 0, seconds = 0;
};

struct TrainResult {
  std::vector<StepLog> log;  // every step of this run (resumed runs: from the resume step on)
  int first_step = 0;        // 0, or the step resumed from
};

using TrainProgress = std::function<void(const StepLog& step, int total)>;

// Trains `model` in place. With `resume`, the weights, the optimiser state, the step and the
// sampler's RNG come from the newest checkpoint folder in options.out_dir (Error when it holds
// none); the run then gives the same bits as one that was never interrupted.
TrainResult Train(model::Dust3r& model, const PairSampler& data, const TrainOptions& options,
                  bool resume = false, const TrainProgress& progress = {});

// loss.png: the per-step loss (light) and its running mean over 50 steps (dark), linear axis.
std::string PlotLossPng(const std::vector<StepLog>& log);

// The losses of loss.csv (for resume, and for tests).
std::vector<StepLog> ReadLossCsv(const std::string& path);

// "trained steps A..B in T; mean loss of the last N steps L" and the files written.
std::string DescribeTraining(const TrainResult& result, const TrainOptions& options);

}  // namespace test3r::train
