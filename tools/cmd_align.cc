// test3r align: global alignment + exports from saved pair predictions alone (a --save-pairs file,
// or any file in the format of docs/pairs_format.md).

#include <iostream>
#include <memory>
#include <optional>

#include "alignment_flags.h"
#include "commands.h"
#include "output.h"
#include "runtime_flags.h"
#include "test3r/recon/pairs_file.h"
#include "test3r/util/fs.h"

namespace test3r::cli {
namespace {

struct AlignArgs {
  std::string pairs, out;
  model::RuntimeOptions runtime;
  recon::ReconstructOptions options;
  AlignmentFlags alignment;
};

void RunAlign(AlignArgs& a) {
  recon::ReconstructOptions& o = a.options;
  o.Validate();
  model::ApplyThreads(a.runtime);
  const c10::Device device = model::ResolveDevice(a.runtime);
  const Stopwatch load_time;
  recon::PairsFile file = recon::LoadPairs(a.pairs);
  a.alignment.Resolve(&o);
  exporter::CheckSceneFolder(a.out, a.alignment.exports.overwrite, {a.pairs});
  align::PairPredictions& p = file.predictions;
  for (auto* list : {&p.pts3d_i, &p.conf_i, &p.pts3d_j, &p.conf_j})
    for (auto& t : *list) t = t.to(device);
  const double load = load_time.Seconds();
  int with_rgb = 0;
  for (const auto& im : file.images) with_rgb += im.rgb.defined();
  std::cout << "pairs: " << p.edges.size() << " over " << file.images.size() << " images from "
            << a.pairs << (with_rgb ? "" : " (no pixels: points coloured grey)") << "\n";
  if (o.mask_sky && with_rgb < static_cast<int>(file.images.size()))
    std::cout << "note: --mask-sky skips the images whose pixels the file does not hold\n";

  std::optional<ProgressBar> bar;
  recon::ReconstructHooks hooks;
  hooks.alignment_progress = AlignmentProgress(o.align.niter, &bar);
  const recon::ReconstructResult r =
      recon::Reconstruct(nullptr, {{}, std::move(file.images), std::move(p)}, o, hooks);
  EndBar(&bar);
  for (const std::string& note : r.focal_notes) std::cout << note << "\n";
  std::cout << recon::DescribeScene(r.scene, r.used_pair_viewer);
  const Stopwatch export_time;
  std::cout << exporter::DescribeExport(
                   exporter::ExportScene(r.scene, r.images, a.out, a.alignment.Exports(r, o)),
                   a.out)
            << FormatStages({{"load", load},
                             {"alignment", r.seconds.alignment},
                             {"export", export_time.Seconds()}});
}

}  // namespace

void RegisterAlign(CLI::App& app) {
  auto args = std::make_shared<AlignArgs>();
  CLI::App* cmd = app.add_subcommand(
      "align", "global alignment + exports from saved pair predictions (reconstruct --save-pairs)");
  AddOptions(*cmd, {OptionSpec{"pairs", &args->pairs,
                               "pair predictions (.safetensors, docs/pairs_format.md)"}
                        .Required(),
                    OptionSpec{"out", &args->out, "output directory"}.Required()});
  AddOptions(*cmd, model::RuntimeOptionTable(&args->runtime, /*with_dtype=*/false));
  AddAlignmentFlags(*cmd, &args->options, &args->alignment);
  cmd->callback([args] { RunAlign(*args); });
}

}  // namespace test3r::cli
