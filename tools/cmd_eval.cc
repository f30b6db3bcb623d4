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
#include "tuning_flags.h"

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
  TuneFlags tune;
  std::string shard = "0/1";
};

std::string MethodLabel(const ModelSource& s) {
  if (s.weights.empty()) return "random-init";
  fs::path p(s.weights);
  if (p.filename() == "model.safetensors" || p.filename().empty()) p = p.parent_path();
  return p.stem().string();
}

void RunEval(EvalArgs& a) {
  eval::EvalOptions& o = a.options;
  o.dataset = eval::ParseDatasetKind(a.dataset);
  o.shard = eval::ParseShard(a.shard);
  if (o.data.max_views < 0) Fail("--max-views ", o.data.max_views, ": must be >= 0");
  if (!(o.reconstruction.icp_threshold > 0))
    Fail("--icp-threshold ", o.reconstruction.icp_threshold, ": must be > 0");
  if (a.ttt) a.model.recon.ttt = a.tune.Resolve();
  a.model.recon.Validate();
  a.model.Validate();
  if (a.ttt) {
    const ttt::TuneOptions t = a.model.Tuning(o.dataset);
    std::cout << "Test3R: lr " << t.lr << ", " << t.epochs << " epoch(s)\n";
  }
  if (o.method.empty()) o.method = MethodLabel(a.source);
  o.settings["model"] = a.source.weights.empty() ? "random-init " + a.source.random_init +
                                                       " seed " + std::to_string(a.source.seed)
                                                 : a.source.weights;
  // Opening the dataset first reports a bad root or scene before the model is loaded.
  const int total = static_cast<int>(
      eval::ShardScenes(static_cast<int>(eval::Dataset::Open(o.dataset, o.data)->scenes().size()),
                        o.shard)
          .size());
  model::Dust3r net = MakeModel(a.source, a.runtime);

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
    std::ostringstream s;
    s << scene;
    if (!result->rerun_reason.empty())
      std::cerr << "\n"
                << scene << ": re-run, its earlier file is " << result->rerun_reason << "\n";
    if (result->resumed) {
      std::cerr << "\n" << scene << ": skipped (done)\n";
      s << " skipped (done)";
    } else if (!result->ok) {
      std::cerr << "\n" << scene << " failed: " << result->error << "\n";
      s << " FAILED";
    } else if (eval::IsDepthBenchmark(o.dataset)) {
      s << " rel " << std::fixed << std::setprecision(2) << result->depth.absrel;
    } else {
      s << " acc " << std::fixed << std::setprecision(4) << result->reconstruction.acc;
    }
    last = s.str();
    if (done < total) bar.Update(done, last);  // Finish draws the last one
  };
  const eval::ModelEvalResult r = eval::EvaluateModel(net, o, a.model, progress, hooks);
  bar.Finish(last);
  if (!r.tuning.empty()) {
    std::cout << "Test3R consistency |X1 - X2| over the triplets, mean of " << r.tuning.size()
              << " scenes: before " << r.mean_consistency_before << ", after "
              << r.mean_consistency_after << " ("
              << (fs::path(o.out_dir) / a.dataset / "ttt.csv").string() << ")\n";
  }
  std::cout << eval::FormatTable(r.summary) << "wrote "
            << (fs::path(o.out_dir) / a.dataset).string()
            << "/{results.csv, summary.json, table.txt, timings.csv, run.json, scenes/*.json}\n";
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
  AddModelFlags(*cmd, &args->source);
  AddRuntimeFlags(*cmd, &args->runtime);
  cmd->add_option("--dataset", args->dataset, "7scenes, nrgbd, dtu, eth3d or synthetic")
      ->required();
  cmd->add_option("--root", o.data.root, "the dataset's folder")->required();
  cmd->add_option("--out", o.out_dir, "output folder (per-scene JSON, results.csv, table)")
      ->required();
  AddSizeFlag(*cmd, &r.size);
  cmd->add_option("--scenes", o.data.scenes,
                  "only these scenes (full names like chess/seq-03 or their first part)")
      ->delimiter(',');
  cmd->add_option("--max-views", o.data.max_views,
                  "at most N views per scene (3D: the first N keyframes; depth: key + N-1 "
                  "sources); 0 = all")
      ->capture_default_str();
  cmd->add_option("--keyframe-every", o.data.keyframe_every,
                  "keyframe stride (0 = the protocol's: 200 for 7scenes, 500 for nrgbd, 1 for "
                  "synthetic)")
      ->capture_default_str();
  cmd->add_option("--split", o.data.split, "7scenes / synthetic split: test or train")
      ->capture_default_str();
  cmd->add_option("--sample-list", o.data.sample_list,
                  "dtu / eth3d: RobustMVD's sample-list pickle (default ROOT/<dataset>.robustmvd"
                  ".mvd.pickle)");
  cmd->add_option("--icp-threshold", o.reconstruction.icp_threshold,
                  "ICP max correspondence distance, scene units")
      ->capture_default_str();
  AddAlignmentFlags(*cmd, &r, nullptr);
  cmd->add_option("--method", o.method, "row label of the table (default: the weights' name)");
  cmd->add_flag("--resume", o.resume,
                "keep the scenes whose file in --out holds a complete result of these settings");
  cmd->add_option("--shard", args->shard, "K/N: only scenes K, K+N, K+2N, ... (eval-merge joins)")
      ->capture_default_str();
  MapOption(*cmd, "shard", "--shard");
  cmd->add_flag("--ttt", args->ttt, "Test3R: tune fresh prompts on every scene before inference");
  AddTuneFlags(*cmd, &args->tune, "ttt-");
  cmd->add_option("--load-prompts", args->model.load_prompts_dir,
                  "a directory of <scene>.safetensors prompts (eval --save-prompts) to use "
                  "without tuning");
  cmd->add_option("--save-prompts", args->model.save_prompts_dir,
                  "with --ttt: write every scene's tuned prompts to this directory");
  MapOption(*cmd, "load_prompts_dir", "--load-prompts");
  MapOption(*cmd, "save_prompts_dir", "--save-prompts");
  cmd->callback([args, cmd] {
    args->model.paper_lr = cmd->count("--ttt-lr") == 0;
    RunEval(*args);
  });
}

}  // namespace test3r::cli
