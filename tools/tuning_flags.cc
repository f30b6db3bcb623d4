#include "tuning_flags.h"

#include <iomanip>
#include <iostream>
#include <sstream>

#include "runtime_flags.h"

namespace test3r::cli {

ttt::TuneOptions TuneFlags::Resolve() const {
  ttt::TuneOptions o = options;
  o.variant = shallow ? model::PromptVariant::kShallow : model::PromptVariant::kDeep;
  o.order = model::ParsePromptOrder(order);
  o.loss = ttt::ParseConsistencyLoss(loss);
  return o;
}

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
  app.add_option("--ttt-loss", f->loss,
                 "l1 (the paper's, on raw pointmaps) or scale-invariant (each pointmap over its "
                 "mean distance first, so shrinking both does not pay)")
      ->capture_default_str();
  app.add_option("--max-triplets", o.triplets.max_triplets, "cap on (ref, src1, src2) triplets")
      ->capture_default_str();
  app.add_flag("--distinct-sources", o.triplets.distinct_sources,
               "drop triplets with src1 == src2");
  app.add_option("--" + prefix + "seed", o.triplets.seed, "seed of the triplet subset and shuffles")
      ->capture_default_str();
  for (const char* name : {"lr", "epochs", "accum", "seed"})
    MapOption(app, std::string("ttt.") + name, "--" + prefix + name);
  MapOption(app, "ttt.prompt_length", "--prompt-length");
  MapOption(app, "ttt.max_triplets", "--max-triplets");
  MapOption(app, "ttt.loss", "--ttt-loss");
}

ttt::TuneProgress TuningProgress(std::optional<ProgressBar>* bar, const std::string& label) {
  return [bar, label](int done, int total, double loss) {
    if (!*bar) bar->emplace(label.empty() ? "test-time training" : label, total);
    std::ostringstream s;
    s << "loss " << std::setprecision(4) << loss;
    (*bar)->Update(done, s.str());
  };
}

void PrintTuning(const ttt::TuneResult& r, const ttt::TuneOptions& o) {
  for (const auto& e : r.epochs) {
    std::cout << "epoch " << e.epoch + 1 << ": mean loss " << std::setprecision(5) << e.mean_loss
              << " over " << r.num_triplets << " triplets, " << e.steps << " steps\n";
  }
  if (o.report_consistency) {
    std::cout << "consistency |X1 - X2| over the triplet set: before " << std::setprecision(5)
              << r.consistency_before << ", after " << r.consistency_after << "\n";
  }
}

}  // namespace test3r::cli
