// test3r eval: the paper's evaluations (Table 1: 3D reconstruction on 7Scenes / NRGBD / synthetic
// scenes; Table 2: multi-view depth on DTU / ETH3D) for a model, scene by scene.

#include <filesystem>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>

#include "alignment_flags.h"
#include "commands.h"
#include "output.h"
#include "runtime_flags.h"
#include "test3r/eval/model_eval.h"
#include "test3r/util/error.h"

namespace fs = std::filesystem;

namespace test3r::cli {
namespace {

struct EvalArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  std::string dataset;
  eval::EvalOptions options;
  eval::ModelEvalOptions model;
  bool ttt = false;
  ttt::TuneRequest tune;
  std::string shard = "0/1";
};

void RunEval(EvalArgs& a) {
  eval::EvalOptions& o = a.options;
  o.dataset = eval::ParseDatasetKind(a.dataset);
  o.shard = eval::ParseShard(a.shard);
  if (a.ttt) a.model.recon.ttt = a.tune.Resolve();
  a.model.Validate(o);
  if (a.ttt)
    std::cout << "Test3R: lr " << a.model.Tuning(o.dataset).lr << ", " << a.model.recon.ttt->epochs
              << " epoch(s)\n";
  if (o.method.empty()) o.method = a.source.Label();
  o.settings["model"] = a.source.Description();
  // Opening the dataset first reports a bad root or scene before the model is loaded.
  const int total = static_cast<int>(
      eval::ShardScenes(static_cast<int>(eval::Dataset::Open(o.dataset, o.data)->scenes().size()),
                        o.shard)
          .size());
  model::Dust3r net = MakeModel(a.source, a.runtime);
  std::cout << "runtime: " << model::DescribeRuntime(a.runtime) << "\n";

  ProgressBar bar("eval " + a.dataset, total);
  std::string current, last;
  int done = 0;
  recon::ReconstructHooks hooks;
  hooks.alignment_progress = [&](int iteration, double) {
    if (iteration % 10 == 0)
      bar.Update(done, current + " align " + std::to_string(iteration) + "/" +
                           std::to_string(a.model.recon.align.niter));
  };
  hooks.ttt_progress = [&](int triplet, int triplets, double loss) {
    std::ostringstream s;
    s << current << " ttt " << triplet << "/" << triplets << " loss " << std::setprecision(3)
      << loss;
    bar.Update(done, s.str());
  };
  const eval::SceneProgress progress = [&](int index, int, const std::string& scene,
                                           const eval::SceneResult* result) {
    current = scene;
    done = index;
    if (result == nullptr) return bar.Update(done, scene);
    if (!result->rerun_reason.empty())
      std::cerr << "\n"
                << scene << ": re-run, its earlier file is " << result->rerun_reason << "\n";
    if (result->resumed) std::cerr << "\n" << scene << ": skipped (done)\n";
    if (!result->ok && !result->resumed)
      std::cerr << "\n" << scene << " failed: " << result->error << "\n";
    last = scene + " " + eval::SceneStatus(*result, o.dataset);
    if (done < total) bar.Update(done, last);  // Finish draws the last one
  };
  const eval::ModelEvalResult r = eval::EvaluateModel(net, o, a.model, progress, hooks);
  bar.Finish(last);
  std::cout << eval::DescribeModelEval(r, o);
  if (!r.summary.scenes.empty() && r.summary.succeeded == 0)
    Fail("eval: all ", r.summary.scenes.size(), " scenes failed (their errors are in results.csv)");
}

}  // namespace

void RegisterEval(CLI::App& app) {
  auto args = std::make_shared<EvalArgs>();
  eval::EvalOptions& o = args->options;
  recon::ReconstructOptions& r = args->model.recon;
  r.align.schedule = "linear";  // Test3R's evaluation (eval/mv_recon/launch.py)
  o.method.clear();
  CLI::App* cmd = app.add_subcommand(
      "eval", "evaluate on 7scenes / nrgbd / synthetic (Acc, Comp, NC) or dtu / eth3d (rel, tau)");
  AddModelFlags(*cmd, &args->source, &args->runtime);
  AddOptions(*cmd, {OptionSpec{"dataset", &args->dataset, "7scenes, nrgbd, dtu, eth3d or synthetic"}
                        .Required()
                        .NoDefault(),
                    model::SizeOption(&r.size)});
  AddOptions(*cmd, eval::EvalOptionTable(&o, &args->model));
  AddAlignmentFlags(*cmd, &r, nullptr);
  AddOptions(*cmd,
             {{"shard", &args->shard, "K/N: only scenes K, K+N, K+2N, ... (eval-merge joins)"},
              {"ttt", &args->ttt, "Test3R: tune fresh prompts on every scene before inference"}});
  AddOptions(*cmd, ttt::TuneOptionTable(&args->tune), "ttt-");
  cmd->callback([args, cmd] {
    args->model.paper_lr = cmd->count("--ttt-lr") == 0;
    RunEval(*args);
  });
}

}  // namespace test3r::cli
