#include "test3r/eval/model_eval.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <sstream>

#include "test3r/model/prompts.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/progress.h"

namespace fs = std::filesystem;

namespace test3r::eval {

ttt::TuneOptions ModelEvalOptions::Tuning(DatasetKind dataset) const {
  ttt::TuneOptions tune = recon.ttt.value_or(ttt::TuneOptions());
  if (paper_lr) {
    const double paper = ttt::TuneOptions::DatasetLearningRate(DatasetName(dataset));
    if (paper > 0) tune.lr = paper;
  }
  return tune;
}

void ModelEvalOptions::Validate(const EvalOptions& eval) const {
  EvalOptions eval_copy = eval;
  ModelEvalOptions copy = *this;
  CheckRanges(EvalOptionTable(&eval_copy, &copy));
  recon.Validate();
  if (recon.ttt && !load_prompts_dir.empty())
    FailOption("load_prompts_dir", load_prompts_dir, "give Test3R tuning or prompts, not both");
  if (!save_prompts_dir.empty() && !recon.ttt)
    FailOption("save_prompts_dir", save_prompts_dir, "needs Test3R tuning");
  if (!load_prompts_dir.empty() && !fs::is_directory(load_prompts_dir))
    FailOption("load_prompts_dir", load_prompts_dir, "not a directory");
}

std::string PromptFileName(const std::string& scene) {
  std::string name = scene;
  for (char& c : name)
    if (c == '/' || c == '\\') c = '_';
  return name + ".safetensors";
}

namespace {

std::string Number(double v) {  // a fixed text form, as RunSettings writes numbers
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.15g", v);  // the shortest form that reads back as v
  if (std::strtod(buf, nullptr) != v) std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

// What of the reconstruction decides the results (not threads, devices or progress).
nlohmann::json ReconstructionSettings(const recon::ReconstructOptions& r,
                                      const std::string& load_prompts_dir) {
  const align::GlobalAlignOptions& a = r.align;
  nlohmann::json s = {{"size", r.size},
                      {"square_ok", r.square_ok},
                      {"scene_graph", r.scene_graph},
                      {"pair_viewer_for_two", r.pair_viewer_for_two},
                      {"focal", Number(r.focal)},
                      {"clean_depth", r.clean_depth},
                      {"mask_sky", r.mask_sky},
                      {"align.niter", a.niter},
                      {"align.lr", Number(a.lr)},
                      {"align.schedule", a.schedule},
                      {"align.lr_min", Number(a.lr_min)},
                      {"align.init", a.init},
                      {"align.niter_pnp", a.niter_pnp},
                      {"align.dist", a.dist},
                      {"align.conf", a.conf},
                      {"align.min_conf_thr", Number(a.min_conf_thr)},
                      {"align.optimize_pp", a.optimize_pp},
                      {"align.seed", a.seed},
                      {"load_prompts_dir", load_prompts_dir},
                      {"ttt", r.ttt.has_value()}};
  if (r.ttt) {
    const ttt::TuneOptions& t = *r.ttt;
    s.update({{"ttt.prompt_length", t.prompt_length},
              {"ttt.variant", model::ToString(t.variant)},
              {"ttt.order", model::ToString(t.order)},
              {"ttt.lr", Number(t.lr)},
              {"ttt.epochs", t.epochs},
              {"ttt.accum", t.accum},
              {"ttt.beta1", Number(t.beta1)},
              {"ttt.beta2", Number(t.beta2)},
              {"ttt.weight_decay", Number(t.weight_decay)},
              {"ttt.eps", Number(t.eps)},
              {"ttt.max_triplets", t.triplets.max_triplets},
              {"ttt.distinct_sources", t.triplets.distinct_sources},
              {"ttt.seed", t.triplets.seed}});
  }
  return s;
}

}  // namespace

ModelEvalResult EvaluateModel(model::Dust3r& net, EvalOptions options, const ModelEvalOptions& m,
                              const SceneProgress& progress, const recon::ReconstructHooks& hooks) {
  m.Validate(options);
  const model::InputSize input = net->config().Input(m.recon.size);
  options.data.size = input.size;
  options.data.patch_size = input.patch_size;
  recon::ReconstructOptions recon = m.recon;
  if (recon.ttt) recon.ttt = m.Tuning(options.dataset);
  options.settings.update(ReconstructionSettings(recon, m.load_prompts_dir));
  if (!m.save_prompts_dir.empty()) {
    std::error_code ec;
    fs::create_directories(m.save_prompts_dir, ec);
    if (ec) FailOption("save_prompts_dir", m.save_prompts_dir, ec.message());
  }
  const auto& c = net->config();
  ModelEvalResult result;
  const ReconstructFn reconstruct = [&](std::vector<image::Image> images,
                                        const SceneContext& context) {
    net->clear_prompts();  // every scene starts from the network as it is
    if (!m.load_prompts_dir.empty()) {
      const std::string path =
          (fs::path(m.load_prompts_dir) / PromptFileName(context.scene)).string();
      net->set_prompts(model::LoadPrompts(path, c.enc_depth, c.enc_embed_dim));
    }
    const recon::ReconstructResult r =
        recon::Reconstruct(&net, {{}, std::move(images), {}}, recon, hooks);
    net->clear_prompts();
    if (r.tuning) {
      result.tuning.push_back({context.scene, r.tuning->num_triplets, r.tuning->consistency_before,
                               r.tuning->consistency_after, r.seconds.ttt});
      if (!m.save_prompts_dir.empty()) {
        model::SavePrompts((fs::path(m.save_prompts_dir) / PromptFileName(context.scene)).string(),
                           r.tuning->prompts);
      }
    }
    return r.scene;
  };
  result.summary = RunEvaluation(options, reconstruct, progress);
  if (result.tuning.empty()) return result;
  std::ostringstream csv;
  csv << kTuningCsvHeader;
  for (const SceneTuning& t : result.tuning) {
    csv << t.scene << ',' << t.triplets << ',' << t.consistency_before << ',' << t.consistency_after
        << ',' << t.seconds << '\n';
    result.mean_consistency_before += t.consistency_before;
    result.mean_consistency_after += t.consistency_after;
  }
  result.mean_consistency_before /= static_cast<double>(result.tuning.size());
  result.mean_consistency_after /= static_cast<double>(result.tuning.size());
  if (!options.out_dir.empty()) {
    const fs::path dir = fs::path(options.out_dir) / DatasetName(options.dataset);
    fs::create_directories(dir);
    WriteFileAtomic((dir / "ttt.csv").string(), csv.str());
  }
  return result;
}

OptionTable EvalOptionTable(EvalOptions* o, ModelEvalOptions* m) {
  DatasetOptions& d = o->data;
  return {
      OptionSpec{"root", &d.root, "the dataset's folder"}.Required().NoDefault(),
      OptionSpec{"out", &o->out_dir, "output folder (per-scene JSON, results.csv, table)"}
          .Required()
          .NoDefault(),
      OptionSpec{"scenes", &d.scenes,
                 "only these scenes (full names like chess/seq-03 or their first part)"}
          .NoDefault(),
      OptionSpec{"max-views", &d.max_views,
                 "at most N views per scene (3D: the first N keyframes; depth: key + N-1 "
                 "sources); 0 = all",
                 "data.max_views"}
          .Range(0, 10000),
      OptionSpec{"keyframe-every", &d.keyframe_every,
                 "keyframe stride (0 = the protocol's: 200 for 7scenes, 500 for nrgbd, 1 for "
                 "synthetic)",
                 "data.keyframe_every"}
          .Range(0, 1000000),
      {"split", &d.split, "7scenes / synthetic split: test or train"},
      OptionSpec{"sample-list", &d.sample_list,
                 "dtu / eth3d: RobustMVD's sample-list pickle (default "
                 "ROOT/<dataset>.robustmvd.mvd.pickle)"}
          .NoDefault(),
      OptionSpec{"icp-threshold", &o->reconstruction.icp_threshold,
                 "ICP max correspondence distance, scene units", "reconstruction.icp_threshold"}
          .Above(0, 1e6),
      OptionSpec{"method", &o->method, "row label of the table (default: the weights' name)"}
          .NoDefault(),
      {"resume", &o->resume,
       "keep the scenes whose file in the output folder holds a complete result of these settings"},
      OptionSpec{"load-prompts", &m->load_prompts_dir,
                 "a directory of <scene>.safetensors prompts (as save-prompts writes) to use "
                 "without tuning",
                 "load_prompts_dir"}
          .NoDefault(),
      OptionSpec{"save-prompts", &m->save_prompts_dir,
                 "with Test3R tuning: write every scene's tuned prompts to this directory",
                 "save_prompts_dir"}
          .NoDefault()};
}

std::string SceneStatus(const SceneResult& r, DatasetKind dataset) {
  if (r.resumed) return "skipped (done)";
  if (!r.ok) return "FAILED";
  std::ostringstream s;
  if (IsDepthBenchmark(dataset))
    s << "rel " << std::fixed << std::setprecision(2) << r.depth.absrel;
  else
    s << "acc " << std::fixed << std::setprecision(4) << r.reconstruction.acc;
  return s.str();
}

std::string DescribeModelEval(const ModelEvalResult& r, const EvalOptions& o) {
  const fs::path dir = fs::path(o.out_dir) / DatasetName(o.dataset);
  std::ostringstream s;
  if (!r.tuning.empty())
    s << "Test3R consistency |X1 - X2| over the triplets, mean of " << r.tuning.size()
      << " scenes: before " << r.mean_consistency_before << ", after " << r.mean_consistency_after
      << " (" << (dir / "ttt.csv").string() << ")\n";
  s << DescribeSummary(r.summary, o.out_dir);
  return s.str();
}

struct EvalTextProgress::State {
  State(const std::string& label, int scenes) : bar(label, scenes), total(scenes) {}
  ProgressBar bar;
  int total, niter = 0, done = 0;
  DatasetKind dataset{};
  std::ostream* err = nullptr;
  std::string current, last;
};

EvalTextProgress::EvalTextProgress(const std::string& label, int scenes, int align_iterations,
                                   DatasetKind dataset, std::ostream& err)
    : state_(std::make_unique<State>(label, scenes)) {
  state_->niter = align_iterations;
  state_->dataset = dataset;
  state_->err = &err;
}

EvalTextProgress::~EvalTextProgress() = default;

SceneProgress EvalTextProgress::progress() {
  State* s = state_.get();
  return [s](int index, int, const std::string& scene, const SceneResult* result) {
    s->current = scene;
    s->done = index;
    if (result == nullptr) return s->bar.Update(s->done, scene);
    std::ostream& err = *s->err;
    if (!result->rerun_reason.empty())
      err << "\n" << scene << ": re-run, its earlier file is " << result->rerun_reason << "\n";
    if (result->resumed) err << "\n" << scene << ": skipped (done)\n";
    if (!result->ok && !result->resumed)
      err << "\n" << scene << " failed: " << result->error << "\n";
    s->last = scene + " " + SceneStatus(*result, s->dataset);
    if (s->done < s->total) s->bar.Update(s->done, s->last);  // Finish draws the last one
  };
}

recon::ReconstructHooks EvalTextProgress::hooks() {
  State* s = state_.get();
  recon::ReconstructHooks h;
  h.alignment_progress = [s](int iteration, double) {
    if (iteration % 10 == 0)
      s->bar.Update(s->done, s->current + " align " + std::to_string(iteration) + "/" +
                                 std::to_string(s->niter));
  };
  h.ttt_progress = [s](int triplet, int triplets, double loss) {
    std::ostringstream text;
    text << s->current << " ttt " << triplet << "/" << triplets << " loss " << std::setprecision(3)
         << loss;
    s->bar.Update(s->done, text.str());
  };
  return h;
}

void EvalTextProgress::Finish() { state_->bar.Finish(state_->last); }

}  // namespace test3r::eval
