// test3r eval: the paper's evaluations (Table 1: 3D reconstruction on 7Scenes / NRGBD / synthetic
// scenes; Table 2: multi-view depth on DTU / ETH3D) for a model, scene by scene.

#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "commands.h"
#include "common.h"
#include "test3r/eval/runner.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r::cli {

void RegisterSynth(CLI::App& app);    // cmd_synth.cc
void RegisterMetrics(CLI::App& app);  // cmd_metrics.cc

namespace {

struct EvalArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  std::string dataset;
  eval::EvalOptions options;
  recon::ReconstructOptions recon;
  std::vector<std::string> scenes;
  bool ttt = false;
  TuneFlags tune;
  bool lr_given = false;  // --ttt-lr on the command line; else the paper's per-dataset rate
  std::string load_prompts, save_prompts;  // directories of <scene>.safetensors
};

// "chess/seq-03" -> "chess_seq-03.safetensors"
std::string PromptFileName(const std::string& scene) {
  std::string name = scene;
  for (char& c : name)
    if (c == '/' || c == '\\') c = '_';
  return name + ".safetensors";
}

std::string MethodLabel(const ModelSource& s) {
  if (!s.weights.empty()) {
    fs::path p(s.weights);
    if (p.filename() == "model.safetensors" || p.filename().empty()) p = p.parent_path();
    return p.stem().string();
  }
  return "random-init";
}

void RunEval(EvalArgs& a) {
  eval::EvalOptions& o = a.options;
  o.dataset = eval::ParseDatasetKind(a.dataset);
  o.data.scenes = a.scenes;
  if (o.data.max_views < 0) Fail("--max-views ", o.data.max_views, ": must be >= 0");
  if (!(o.reconstruction.icp_threshold > 0)) {
    Fail("--icp-threshold ", o.reconstruction.icp_threshold, ": must be > 0");
  }
  recon::ReconstructOptions& r = a.recon;
  if (r.align.schedule != "cosine" && r.align.schedule != "linear") {
    Fail("--schedule ", r.align.schedule, ": expected cosine or linear");
  }
  if (r.align.niter < 0) Fail("--niter ", r.align.niter, ": must be >= 0");
  if (r.focal < 0) Fail("--focal ", r.focal, ": must be > 0 (or 0 to estimate it)");
  r.size = o.data.size;
  if (a.ttt && !a.load_prompts.empty()) Fail("give --ttt or --load-prompts, not both");
  if (!a.save_prompts.empty() && !a.ttt) Fail("--save-prompts needs --ttt");
  if (!a.load_prompts.empty() && !fs::is_directory(a.load_prompts))
    Fail("--load-prompts ", a.load_prompts, ": not a directory");
  if (!a.save_prompts.empty()) {
    std::error_code ec;
    fs::create_directories(a.save_prompts, ec);
    if (ec) Fail("--save-prompts ", a.save_prompts, ": ", ec.message());
  }
  ttt::TuneOptions tune = ResolveTuneFlags(a.tune);
  if (a.ttt && !a.lr_given) {
    const double paper = ttt::TuneOptions::DatasetLearningRate(a.dataset);
    if (paper > 0) tune.lr = paper;
  }
  if (a.ttt) std::cout << "Test3R: lr " << tune.lr << ", " << tune.epochs << " epoch(s)\n";
  if (o.method.empty()) o.method = MethodLabel(a.source);
  model::ApplyThreads(a.runtime);
  model::ResolveDevice(a.runtime);
  model::ResolveDtype(a.runtime);
  // Opening the dataset first reports a bad root or scene before the model is loaded.
  const size_t total = eval::Dataset::Open(o.dataset, o.data)->scenes().size();
  model::Dust3r net = MakeModel(a.source);
  model::PlaceModel(net, a.runtime);

  ProgressBar bar("eval " + a.dataset, static_cast<int>(total));
  std::string current, last;
  int done = 0;
  recon::ReconstructHooks hooks;
  hooks.alignment_progress = [&](int iteration, double) {
    if (iteration % 10 == 0) {
      bar.Update(done, current + " align " + std::to_string(iteration) + "/" +
                           std::to_string(r.align.niter));
    }
  };
  std::ostringstream ttt_csv;
  ttt_csv << "scene,triplets,consistency_before,consistency_after,seconds\n";
  double before_sum = 0, after_sum = 0;
  int tuned_scenes = 0;
  const eval::ReconstructFn reconstruct = [&](std::vector<image::Image> images,
                                              const eval::SceneContext& context) {
    recon::ReconstructHooks scene_hooks = hooks;
    ttt::TuneResult tuned;
    net->clear_prompts();
    if (a.ttt) {
      scene_hooks.before_inference =
          recon::TestTimeTrainingHook(tune, &tuned, [&](int triplet, int triplets, double loss) {
            std::ostringstream s;
            s << current << " ttt " << triplet << "/" << triplets << " loss "
              << std::setprecision(3) << loss;
            bar.Update(done, s.str());
          });
    } else if (!a.load_prompts.empty()) {
      LoadPromptsInto(net, (fs::path(a.load_prompts) / PromptFileName(context.scene)).string());
    }
    const recon::ReconstructResult result =
        recon::ReconstructImages(net, std::move(images), r, scene_hooks);
    if (a.ttt) {
      ttt_csv << context.scene << ',' << tuned.num_triplets << ',' << tuned.consistency_before
              << ',' << tuned.consistency_after << ',' << result.seconds.ttt << '\n';
      before_sum += tuned.consistency_before;
      after_sum += tuned.consistency_after;
      ++tuned_scenes;
    }
    if (!a.save_prompts.empty()) {
      model::SavePrompts((fs::path(a.save_prompts) / PromptFileName(context.scene)).string(),
                         tuned.prompts);
    }
    net->clear_prompts();
    return result.scene;
  };
  const eval::SceneProgress progress = [&](int index, int, const std::string& scene,
                                           const eval::SceneResult* result) {
    current = scene;
    done = index;
    if (result == nullptr) {
      bar.Update(done, scene);
      return;
    }
    std::ostringstream s;
    s << scene;
    if (!result->ok) {
      std::cerr << "\n" << scene << " failed: " << result->error << "\n";
      s << " FAILED";
    } else if (eval::IsDepthBenchmark(o.dataset)) {
      s << " rel " << std::fixed << std::setprecision(2) << result->depth.absrel;
    } else {
      s << " acc " << std::fixed << std::setprecision(4) << result->reconstruction.acc;
    }
    last = s.str();
    if (done < static_cast<int>(total)) bar.Update(done, last);  // Finish draws the last one
  };
  const eval::EvalSummary summary = eval::RunEvaluation(o, reconstruct, progress);
  bar.Finish(last);
  if (tuned_scenes > 0) {
    const fs::path dir = fs::path(o.out_dir) / a.dataset;
    fs::create_directories(dir);
    WriteFileAtomic((dir / "ttt.csv").string(), ttt_csv.str());
    std::cout << "Test3R consistency |X1 - X2| over the triplets, mean of " << tuned_scenes
              << " scenes: before " << before_sum / tuned_scenes << ", after "
              << after_sum / tuned_scenes << " (" << (dir / "ttt.csv").string() << ")\n";
  }
  std::cout << eval::FormatTable(summary) << "wrote " << (fs::path(o.out_dir) / a.dataset).string()
            << "/{results.csv, summary.json, table.txt, scenes/*.json}\n";
}

void RegisterEval(CLI::App& app) {
  auto args = std::make_shared<EvalArgs>();
  eval::EvalOptions& o = args->options;
  recon::ReconstructOptions& r = args->recon;
  // Test3R's evaluation (eval/mv_recon/launch.py): global alignment with a linear schedule.
  r.align.schedule = "linear";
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
  cmd->add_option("--size", o.data.size, "network input: 512 (512x384) or 224 (224x224)")
      ->capture_default_str();
  cmd->add_option("--scenes", args->scenes,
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
  cmd->add_option("--niter", r.align.niter, "global-alignment iterations")->capture_default_str();
  cmd->add_option("--schedule", r.align.schedule, "global-alignment schedule: linear or cosine")
      ->capture_default_str();
  cmd->add_option("--lr", r.align.lr, "global-alignment learning rate")->capture_default_str();
  cmd->add_option("--focal", r.focal,
                  "known focal in network pixels for every view, not optimised (0 = estimate)")
      ->capture_default_str();
  cmd->add_option("--method", o.method, "row label of the table (default: the weights' name)");
  cmd->add_flag("--ttt", args->ttt, "Test3R: tune fresh prompts on every scene before inference");
  AddTuneFlags(*cmd, &args->tune, "ttt-");
  cmd->add_option("--load-prompts", args->load_prompts,
                  "a directory of <scene>.safetensors prompts (eval --save-prompts) to use "
                  "without tuning");
  cmd->add_option("--save-prompts", args->save_prompts,
                  "with --ttt: write every scene's tuned prompts to this directory");
  cmd->callback([args, cmd] {
    args->lr_given = cmd->count("--ttt-lr") > 0;
    RunEval(*args);
  });
}

}  // namespace

void RegisterEvaluation(CLI::App& app) {
  RegisterSynth(app);
  RegisterMetrics(app);
  RegisterEval(app);
}

}  // namespace test3r::cli
