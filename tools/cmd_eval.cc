// test3r eval: the paper's evaluations (Table 1: 3D reconstruction on 7Scenes / NRGBD / synthetic
// scenes; Table 2: multi-view depth on DTU / ETH3D) for a model, scene by scene.

#include <filesystem>
#include <iostream>
#include <memory>

#include "alignment_flags.h"
#include "commands.h"
#include "runtime_flags.h"
#include "test3r/eval/datasets.h"
#include "test3r/eval/model_eval.h"
#include "test3r/util/error.h"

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
  bool overwrite = false;
};

// The files of an earlier evaluation in OUT/<dataset>/ (a user's tables among them) are continued
// with --resume or replaced with --overwrite, never silently.
void CheckEarlierEvaluation(const eval::EvalOptions& o, bool overwrite) {
  namespace fs = std::filesystem;
  if (o.out_dir.empty() || o.resume || overwrite) return;
  const fs::path dir = fs::path(o.out_dir) / eval::DatasetName(o.dataset);
  for (const char* name :
       {"results.csv", "summary.json", "table.txt", "run.json", "timings.csv", "scenes"}) {
    std::error_code ec;
    if (fs::exists(dir / name, ec))
      Fail("eval: ", (dir / name).string(),
           " exists (an earlier evaluation): pass --resume to continue it or --overwrite to "
           "replace it");
  }
}

void RunEval(EvalArgs& a) {
  eval::EvalOptions& o = a.options;
  o.dataset = eval::ParseDatasetKind(a.dataset);
  o.shard = eval::ParseShard(a.shard);
  if (a.ttt) a.model.recon.ttt = a.tune.Resolve();
  a.model.Validate(o);
  CheckEarlierEvaluation(o, a.overwrite);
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
  eval::EvalTextProgress text("eval " + a.dataset, total, a.model.recon.align.niter, o.dataset,
                              std::cerr);
  const eval::ModelEvalResult r =
      eval::EvaluateModel(net, o, a.model, text.progress(), text.hooks());
  text.Finish();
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
              {"ttt", &args->ttt, "Test3R: tune fresh prompts on every scene before inference"},
              {"overwrite", &args->overwrite,
               "replace the files of an earlier evaluation in --out/<dataset>/ (without it or "
               "--resume such a folder is refused)"}});
  AddOptions(*cmd, ttt::TuneOptionTable(&args->tune), "ttt-");
  cmd->callback([args, cmd] {
    args->model.paper_lr = cmd->count("--ttt-lr") == 0;
    RunEval(*args);
  });
}

}  // namespace test3r::cli
