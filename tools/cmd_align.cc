// test3r align: global alignment + exports from saved pair predictions alone (a --save-pairs file,
// or any file in the format of docs/pairs_format.md).

#include <torch/torch.h>

#include <chrono>
#include <iostream>
#include <memory>
#include <optional>

#include "commands.h"
#include "common.h"
#include "test3r/export/exporter.h"
#include "test3r/model/runtime.h"
#include "test3r/recon/pairs_file.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/util/error.h"

namespace test3r::cli {

// Defined in cmd_reconstruct.cc (shared by both subcommands).
void AddAlignmentFlags(CLI::App& cmd, recon::ReconstructOptions* o, exporter::ExportOptions* e,
                       std::string* poses_json);
void ValidateAlignmentFlags(const recon::ReconstructOptions& o);
void PrepareOutputDir(const std::string& out);
align::ProgressCallback AlignmentProgress(int niter, std::optional<ProgressBar>* bar);
void PrintSceneResult(const align::Scene& scene, bool pair_viewer);
void PrintExport(const exporter::ExportSummary& s, const std::string& out);
void PrintStages(const std::vector<std::pair<std::string, double>>& stages);

namespace {

struct AlignArgs {
  std::string pairs;
  std::string out;
  std::string poses;
  model::RuntimeOptions runtime;
  recon::ReconstructOptions options;
  exporter::ExportOptions exports;
};

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

void RunAlign(AlignArgs& a) {
  recon::ReconstructOptions& o = a.options;
  ValidateAlignmentFlags(o);
  model::ApplyThreads(a.runtime);
  const c10::Device device = model::ResolveDevice(a.runtime);

  auto start = Clock::now();
  recon::PairsFile file = recon::LoadPairs(a.pairs);
  if (!a.poses.empty())
    exporter::ApplyKnownCameras(exporter::ReadCamerasJson(a.poses), file.images, a.poses, &o.align);
  PrepareOutputDir(a.out);
  align::PairPredictions& p = file.predictions;
  for (auto* list : {&p.pts3d_i, &p.conf_i, &p.pts3d_j, &p.conf_j})
    for (auto& t : *list) t = t.to(device);
  const double load = Since(start);
  int with_rgb = 0;
  for (const auto& im : file.images) with_rgb += im.rgb.defined();
  std::cout << "pairs: " << p.edges.size() << " over " << file.images.size() << " images from "
            << a.pairs << (with_rgb ? "" : " (no pixels: points coloured grey)") << "\n";
  if (o.mask_sky && with_rgb < static_cast<int>(file.images.size()))
    std::cout << "note: --mask-sky skips the images whose pixels the file does not hold\n";

  start = Clock::now();
  std::optional<ProgressBar> bar;
  bool pair_viewer = false;
  const align::Scene scene = recon::AlignPredictions(
      p, file.images, o, AlignmentProgress(o.align.niter, &bar), &pair_viewer);
  if (bar) std::cerr << "\n";
  const double alignment = Since(start);
  PrintSceneResult(scene, pair_viewer);

  start = Clock::now();
  a.exports.min_conf_thr = o.align.min_conf_thr;
  a.exports.pair_viewer = pair_viewer;
  const exporter::ExportSummary s = exporter::ExportScene(scene, file.images, a.out, a.exports);
  const double export_s = Since(start);
  PrintExport(s, a.out);
  PrintStages({{"load", load}, {"alignment", alignment}, {"export", export_s}});
}

}  // namespace

void RegisterAlign(CLI::App& app) {
  auto args = std::make_shared<AlignArgs>();
  CLI::App* cmd = app.add_subcommand(
      "align", "global alignment + exports from saved pair predictions (reconstruct --save-pairs)");
  cmd->add_option("--pairs", args->pairs, "pair predictions (.safetensors, docs/pairs_format.md)")
      ->required();
  cmd->add_option("--out", args->out, "output directory")->required();
  cmd->add_option("--device", args->runtime.device, "cpu or cuda")->capture_default_str();
  cmd->add_option("--threads", args->runtime.threads, "LibTorch intra-op threads (0 = all cores)")
      ->capture_default_str();
  AddAlignmentFlags(*cmd, &args->options, &args->exports, &args->poses);
  cmd->callback([args] { RunAlign(*args); });
}

}  // namespace test3r::cli
