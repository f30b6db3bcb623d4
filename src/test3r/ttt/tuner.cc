#include "test3r/ttt/tuner.h"

#include <torch/torch.h>

#include <iomanip>
#include <sstream>

#include "test3r/util/error.h"
#include "test3r/util/finite.h"

namespace test3r::ttt {

double TuneOptions::DatasetLearningRate(const std::string& dataset) {
  static const std::map<std::string, double> kRates = {
      {"7scenes", 1e-5}, {"nrgbd", 8e-5}, {"dtu", 4e-5}, {"eth3d", 1e-5}};
  auto it = kRates.find(dataset);
  return it == kRates.end() ? 0.0 : it->second;
}

void FreezeWeights(model::Dust3r& model) {
  for (auto& p : model->parameters(true)) p.set_requires_grad(false);
}

ConsistencyLoss ParseConsistencyLoss(const std::string& name) {
  if (name == "l1") return ConsistencyLoss::kL1;
  if (name == "scale-invariant") return ConsistencyLoss::kScaleInvariant;
  FailOption("ttt.loss", name, "expected l1 or scale-invariant");
}

const char* ToString(ConsistencyLoss loss) {
  return loss == ConsistencyLoss::kL1 ? "l1" : "scale-invariant";
}

namespace {
// A pointmap [H, W, 3] over its mean distance to the origin (camera 1's centre).
at::Tensor OverMeanDistance(const at::Tensor& x) {
  return x / x.norm(2, -1).mean().clamp_min(1e-8);
}
}  // namespace

at::Tensor PointmapConsistency(const at::Tensor& x1, const at::Tensor& x2, ConsistencyLoss loss) {
  if (loss == ConsistencyLoss::kScaleInvariant)
    return (OverMeanDistance(x1) - OverMeanDistance(x2)).abs().mean();
  return (x1 - x2).abs().mean();
}

at::Tensor TripletLoss(model::Dust3r& model, const at::Tensor& ref, const at::Tensor& src1,
                       const at::Tensor& src2, ConsistencyLoss loss) {
  const bool same_size = ref.sizes() == src1.sizes() && ref.sizes() == src2.sizes();
  model::Encoded e_ref, e_src1, e_src2;
  if (same_size) {  // one encoder batch of three: ref is encoded once
    model::Encoded all = model->encode(torch::cat({ref, src1, src2}));
    e_ref = all.Slice(0, 1);
    e_src1 = all.Slice(1, 2);
    e_src2 = all.Slice(2, 3);
  } else {
    e_ref = model->encode(ref);
    e_src1 = model->encode(src1);
    e_src2 = model->encode(src2);
  }
  const int64_t H = e_ref.height, W = e_ref.width;
  at::Tensor x1, x2;
  if (e_src1.height == e_src2.height && e_src1.width == e_src2.width) {  // both pairs in one batch
    model::Decoded d =
        model->decode(model::Encoded::Cat({e_ref, e_ref}), model::Encoded::Cat({e_src1, e_src2}));
    at::Tensor pts = model->head(1, d.view1, H, W).pts3d;
    x1 = pts[0];
    x2 = pts[1];
  } else {
    x1 = model->head(1, model->decode(e_ref, e_src1).view1, H, W).pts3d[0];
    x2 = model->head(1, model->decode(e_ref, e_src2).view1, H, W).pts3d[0];
  }
  return PointmapConsistency(x1, x2, loss);
}

double MeanConsistency(model::Dust3r& model, const std::vector<at::Tensor>& images,
                       const std::vector<Triplet>& triplets) {
  torch::NoGradGuard no_grad;
  double sum = 0;
  for (const auto& t : triplets) {
    sum += TripletLoss(model, images[t.ref], images[t.src1], images[t.src2]).item<double>();
  }
  return triplets.empty() ? 0.0 : sum / static_cast<double>(triplets.size());
}

TuneResult Tune(model::Dust3r& model, const std::vector<at::Tensor>& images, const TuneOptions& o,
                const TuneProgress& progress) {
  TuneRequest request{o};
  CheckRanges(TuneOptionTable(&request));
  CheckTuningImages(images.size());
  FreezeWeights(model);
  model->eval();
  const auto& c = model->config();
  const c10::Device device = model->enc_norm->weight.device();
  model::Prompts prompts =
      model::ZeroPrompts(c.enc_depth, c.enc_embed_dim, o.prompt_length, o.variant, o.order);
  prompts.tokens = prompts.tokens.to(device).set_requires_grad(true);
  model->set_prompts(prompts);
  model->set_checkpointing(o.low_memory);
  struct CheckpointingOff {  // also when tuning throws
    model::Dust3r& m;
    ~CheckpointingOff() { m->set_checkpointing(false); }
  } checkpointing_off{model};

  TuneResult result;
  std::vector<Triplet> triplets = MakeTriplets(static_cast<int>(images.size()), o.triplets);
  result.num_triplets = static_cast<int>(triplets.size());
  result.triplets = triplets;
  if (o.report_consistency) result.consistency_before = MeanConsistency(model, images, triplets);

  torch::optim::AdamW optimizer({prompts.tokens}, torch::optim::AdamWOptions(o.lr)
                                                      .betas({o.beta1, o.beta2})
                                                      .weight_decay(o.weight_decay)
                                                      .eps(o.eps));
  const int total = o.epochs * result.num_triplets;
  int done = 0;
  for (int epoch = 0; epoch < o.epochs; ++epoch) {
    ShuffleTriplets(&triplets, o.triplets.seed, epoch);
    EpochSummary summary;
    summary.epoch = epoch;
    double sum = 0;
    optimizer.zero_grad();
    for (size_t k = 0; k < triplets.size(); ++k) {
      const Triplet& t = triplets[k];
      at::Tensor loss = TripletLoss(model, images[t.ref], images[t.src1], images[t.src2], o.loss);
      (loss / static_cast<double>(o.accum)).backward();
      const double value = loss.item<double>();
      result.losses.push_back(value);
      sum += value;
      const bool group_end =
          (k + 1) % static_cast<size_t>(o.accum) == 0 || k + 1 == triplets.size();
      if (group_end) {  // a trailing partial group also takes a step
        optimizer.step();
        optimizer.zero_grad();
        ++summary.steps;
      }
      ++done;
      if (progress) progress(done, total, sum / static_cast<double>(k + 1));
    }
    summary.mean_loss = sum / static_cast<double>(triplets.size());
    result.epochs.push_back(summary);
  }
  prompts.tokens = prompts.tokens.detach();
  try {
    CheckFinite(prompts.tokens, "Test3R tuning diverged (try a lower learning rate): prompts");
  } catch (const Error&) {
    model->clear_prompts();  // not the diverged ones
    throw;
  }
  model->set_prompts(prompts);
  result.prompts = prompts;
  if (o.report_consistency) result.consistency_after = MeanConsistency(model, images, triplets);
  return result;
}

void CheckTuningImages(size_t count) {
  if (count < 2)
    Fail("Test3R needs at least two images (each triplet pairs a reference with other views), got ",
         count);
  if (count > kMaxTuningImages)
    Fail("Test3R on ", count, " images: at most ", kMaxTuningImages,
         " (every (ref, src1, src2) triplet is listed before --max-triplets picks from them)");
}

TuneOptions TuneRequest::Resolve() const {
  TuneOptions o = options;
  o.variant = shallow ? model::PromptVariant::kShallow : model::PromptVariant::kDeep;
  o.order = model::ParsePromptOrder(order);
  o.loss = ParseConsistencyLoss(loss);
  if (memory != "low" && memory != "fast") FailOption("ttt.memory", memory, "expected low or fast");
  o.low_memory = memory == "low";
  return o;
}

OptionTable TuneOptionTable(TuneRequest* r) {
  TuneOptions& o = r->options;
  return {
      OptionSpec{"lr", &o.lr,
                 "AdamW learning rate (paper: 7Scenes 1e-5, NRGBD 8e-5, DTU 4e-5, ETH3D 1e-5)",
                 "ttt.lr"}
          .Prefixable()
          .Above(0, 1),
      OptionSpec{"epochs", &o.epochs, "passes over the triplet set", "ttt.epochs"}
          .Prefixable()
          .Range(1, 10000),
      OptionSpec{"accum", &o.accum, "triplets per optimiser step (loss divided by it)", "ttt.accum"}
          .Prefixable()
          .Range(1, 10000),
      OptionSpec{"prompt-length", &o.prompt_length, "prompt tokens per layer (Np)",
                 "ttt.prompt_length"}
          .Range(1, model::kMaxPromptLength),
      {"shallow", &r->shallow, "Test3R-S: one prompt set before the first layer only"},
      {"prompt-order", &r->order, "paper, or official (the Test3R repository's insertion order)"},
      {"ttt-loss", &r->loss,
       "l1 (the paper's, on raw pointmaps) or scale-invariant (each pointmap over its mean "
       "distance first, so shrinking both does not pay)",
       "ttt.loss"},
      {"ttt-memory", &r->memory,
       "low (recompute activations in backward: about a quarter of the memory, one more forward "
       "per step) or fast (keep them)",
       "ttt.memory"},
      OptionSpec{"max-triplets", &o.triplets.max_triplets,
                 "hard cap on (ref, src1, src2) triplets (the paper's rule draws this many)",
                 "ttt.max_triplets"}
          .Range(1, 1000000),
      OptionSpec{"triplets-per-image", &o.triplets.per_image,
                 "a sparse scene graph's budget: this many triplets per image, both sources "
                 "adjacent to ref (the complete graph keeps the paper's rule)",
                 "ttt.per_image"}
          .Range(1, 10000),
      {"distinct-sources", &o.triplets.distinct_sources, "drop triplets with src1 == src2"},
      OptionSpec{"seed", &o.triplets.seed, "seed of the triplet subset and shuffles", "ttt.seed"}
          .Prefixable()
          .AnyValue()};
}

std::string DescribeTuning(const TuneResult& r, const TuneOptions& o) {
  std::ostringstream s;
  for (const auto& e : r.epochs)
    s << "epoch " << e.epoch + 1 << ": mean loss " << std::setprecision(5) << e.mean_loss
      << " over " << r.num_triplets << " triplets, " << e.steps << " steps\n";
  if (o.report_consistency)
    s << "consistency |X1 - X2| over the triplet set: before " << std::setprecision(5)
      << r.consistency_before << ", after " << r.consistency_after << "\n";
  return s.str();
}

}  // namespace test3r::ttt
