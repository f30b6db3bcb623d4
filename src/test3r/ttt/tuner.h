#pragma once

// Test3R test-time training: tune the prompts of a frozen DUSt3R so that the pointmaps of a
// reference view predicted with two different source views agree (L1), with AdamW.

#include <ATen/core/Tensor.h>

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "test3r/model/dust3r.h"
#include "test3r/model/prompts.h"
#include "test3r/ttt/triplets.h"
#include "test3r/util/options.h"

namespace test3r::ttt {

// What the test-time objective compares between the two pointmaps of the reference view.
enum class ConsistencyLoss {
  kL1,  // mean |X1 - X2| on the raw pointmaps, as the paper (lowered by shrinking both)
  // Each pointmap divided by its own mean distance to the origin first, so that shrinking both
  // predictions does not lower the loss; only their shapes are compared.
  kScaleInvariant,
};
ConsistencyLoss ParseConsistencyLoss(const std::string& name);  // "l1" | "scale-invariant"
const char* ToString(ConsistencyLoss loss);

struct TuneOptions {
  // Defaults of the paper and of the official evaluation script.
  int64_t prompt_length = 32;
  model::PromptVariant variant = model::PromptVariant::kDeep;
  model::PromptOrder order = model::PromptOrder::kPaper;
  double lr = 1e-5;
  int epochs = 1;
  int accum = 2;  // triplets per optimiser step; the loss is divided by it, as upstream
  double beta1 = 0.9, beta2 = 0.95, weight_decay = 0.0, eps = 1e-8;
  TripletOptions triplets;
  ConsistencyLoss loss = ConsistencyLoss::kL1;  // the paper's
  // Activation checkpointing during tuning (Dust3r::set_checkpointing): at 512x384 the step's
  // peak memory falls from several times an inference pair's to about 1.3x, for one more
  // forward per step. Same gradients to rounding.
  bool low_memory = true;
  // Mean raw L1 |X1 - X2| over the triplet set before and after tuning (whatever the loss).
  bool report_consistency = true;

  // The paper's per-dataset learning rates (appendix); 0 for an unknown name.
  static double DatasetLearningRate(const std::string& dataset);
};

// Tuning options as a user states them: the variant, order and loss by name (front ends).
struct TuneRequest {
  TuneOptions options;
  bool shallow = false;
  std::string order = "paper";
  std::string loss = "l1";
  std::string memory = "low";   // low | fast
  TuneOptions Resolve() const;  // Error naming a bad order, loss or memory mode
};
// lr, epochs, accum and seed are prefixable: a front end that also has the alignment's lr puts a
// prefix before them (the CLI's ttt-); OptionError keys are ttt.<name>.
OptionTable TuneOptionTable(TuneRequest* request);

struct EpochSummary {
  int epoch = 0;
  double mean_loss = 0;  // running mean of the training losses during the epoch
  int steps = 0;
};

struct TuneResult {
  model::Prompts prompts;
  std::vector<EpochSummary> epochs;
  std::vector<double> losses;      // every triplet's training loss, in order
  double consistency_before = -1;  // mean |X1 - X2| over the triplet set (if reported)
  double consistency_after = -1;
  int num_triplets = 0;
  std::vector<Triplet> triplets;  // the set tuned on, in MakeTriplets' order
};

// (triplets done, total, running loss)
using TuneProgress = std::function<void(int, int, double)>;

// n^3 triplets are enumerated: 200 images give 8M (about 100 MB).
inline constexpr size_t kMaxTuningImages = 200;
// Test3R's triplets pair a reference with other views: an Error for fewer than two images (or
// more than kMaxTuningImages).
void CheckTuningImages(size_t count);

// The per-epoch losses and (if reported) the consistency before and after, one per line.
std::string DescribeTuning(const TuneResult& result, const TuneOptions& options);

// images: one [1,3,H,W] tensor per view (already on the model's device). Fresh zero prompts and a
// fresh optimiser for every call (i.e. per scene). The model's own weights are frozen
// (requires_grad false) and are never given gradients. On return the model holds the tuned prompts.
TuneResult Tune(model::Dust3r& model, const std::vector<at::Tensor>& images,
                const TuneOptions& options, const TuneProgress& progress = {});

// The loss between two pointmaps [H, W, 3] of the same view.
at::Tensor PointmapConsistency(const at::Tensor& x1, const at::Tensor& x2, ConsistencyLoss loss);

// The consistency loss of one triplet, as a differentiable scalar: ref is encoded once and used for
// both pairs, the two pairs run as one batch where shapes allow, and only head 1 runs.
at::Tensor TripletLoss(model::Dust3r& model, const at::Tensor& ref, const at::Tensor& src1,
                       const at::Tensor& src2, ConsistencyLoss loss = ConsistencyLoss::kL1);

// Mean raw L1 consistency over the triplets, without gradients.
double MeanConsistency(model::Dust3r& model, const std::vector<at::Tensor>& images,
                       const std::vector<Triplet>& triplets);

// Sets requires_grad false on every network weight.
void FreezeWeights(model::Dust3r& model);

}  // namespace test3r::ttt
