// test3r reconstruct: photos -> pairwise inference -> global alignment -> exports.

#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>

#include "alignment_flags.h"
#include "commands.h"
#include "output.h"
#include "runtime_flags.h"
#include "test3r/image/image.h"
#include "test3r/recon/pairs_file.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/overwrite_guard.h"

namespace test3r::cli {
namespace {

struct ReconstructArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  std::vector<std::string> images;
  std::string images_dir, out, save_pairs, save_prompts;
  bool save_pairs_images = false;
  recon::ReconstructOptions options;
  AlignmentFlags alignment;
  bool ttt = false;  // Test3R test-time training before the inference
  ttt::TuneRequest tune;
};

// True when `file`'s folder is `out` (compared after resolving both as far as they exist): such a
// file may be given before `out` exists, which the run creates.
bool DirectlyInside(const std::string& file, const std::string& out) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path dir = fs::weakly_canonical(fs::absolute(file, ec).parent_path(), ec);
  const fs::path folder = fs::weakly_canonical(fs::absolute(out, ec), ec);
  return !ec && dir == folder;
}

// Creates the folder of an output file when it is missing (the output folder, see DirectlyInside).
void CreateFolderOf(const std::string& file, const std::string& flag) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path dir = fs::absolute(file, ec).parent_path();
  if (!ec) fs::create_directories(dir, ec);
  if (ec) Fail(flag, " ", file, ": cannot create ", dir.string(), ": ", ec.message());
}

void RunReconstruct(ReconstructArgs& a) {
  recon::ReconstructOptions& o = a.options;
  if (a.ttt && !a.source.prompts.empty()) Fail("give --ttt or --load-prompts, not both");
  if (!a.save_prompts.empty() && !a.ttt) Fail("--save-prompts needs --ttt");
  if (a.ttt) o.ttt = a.tune.Resolve();
  o.Validate();
  if (!a.images.empty() && !a.images_dir.empty()) Fail("give IMAGES... or --images DIR, not both");
  const std::vector<std::string> paths =
      a.images_dir.empty() ? a.images : image::ListImages(a.images_dir);
  if (paths.empty()) Fail("no images: give IMAGES... or --images DIR");
  a.alignment.Resolve(&o);
  std::vector<std::string> inputs = a.source.Files();
  inputs.insert(inputs.end(), paths.begin(), paths.end());
  exporter::CheckSceneFolder(a.out, a.alignment.exports.overwrite, inputs);
  std::error_code ec;
  for (const auto& [file, flag] :
       {std::pair{a.save_pairs, "--save-pairs"}, std::pair{a.save_prompts, "--save-prompts"}}) {
    if (file.empty()) continue;
    // A file in OUT before OUT exists: CheckSceneFolder has checked that OUT can be created.
    if (std::filesystem::exists(a.out, ec) || !DirectlyInside(file, a.out))
      CheckOutputFile(file, flag);
    CheckNotAnInput(file, inputs, flag);
  }
  // Not part of OUT's record: an existing file is replaced only when asked.
  if (!a.save_pairs.empty() && std::filesystem::exists(a.save_pairs, ec) &&
      !a.alignment.exports.overwrite)
    Fail("--save-pairs ", a.save_pairs, ": the file exists: pass --overwrite to replace it");
  const Stopwatch load_time;
  model::Dust3r net = MakeModel(a.source, a.runtime);
  std::cout << "runtime: " << model::DescribeRuntime(a.runtime) << "\n";

  std::optional<ProgressBar> ttt_bar, infer_bar, align_bar;
  const double model_load = load_time.Seconds();
  recon::ReconstructHooks hooks;
  hooks.ttt_progress = TuningProgress(&ttt_bar);
  hooks.inference_progress = [&](int done, int total) {
    if (!infer_bar) EndBar(&ttt_bar), infer_bar.emplace("inference", total);
    infer_bar->Update(done);
  };
  hooks.after_inference = [&](const recon::ReconstructResult& r) {
    EndBar(&infer_bar);
    std::cout << recon::DescribeInference(r, o, paths.size());
    if (!a.save_pairs.empty()) {
      CreateFolderOf(a.save_pairs, "--save-pairs");
      recon::SavePairs(a.save_pairs, r.predictions, r.images, a.save_pairs_images);
      std::cout << "saved the pair predictions to " << a.save_pairs << "\n";
    }
  };
  hooks.alignment_progress = AlignmentProgress(o.align.niter, &align_bar);
  const recon::ReconstructResult r = recon::Reconstruct(&net, {paths, {}, {}}, o, hooks);
  EndBar(&align_bar);
  std::cout << recon::DescribeScene(r.scene, r.used_pair_viewer);
  if (!a.save_prompts.empty()) {
    CreateFolderOf(a.save_prompts, "--save-prompts");
    model::SavePrompts(a.save_prompts, r.tuning->prompts);
    std::cout << "wrote the tuned prompts to " << a.save_prompts << "\n";
  }

  const Stopwatch export_time;
  std::cout << exporter::DescribeExport(
      exporter::ExportScene(r.scene, r.images, a.out, a.alignment.Exports(r, o)), a.out);
  std::cout << FormatStages({{"load", model_load + r.seconds.load},
                             {"ttt", r.seconds.ttt},
                             {"inference", r.seconds.inference},
                             {"alignment", r.seconds.alignment},
                             {"export", export_time.Seconds()}});
}

}  // namespace

void RegisterReconstruct(CLI::App& app) {
  auto args = std::make_shared<ReconstructArgs>();
  CLI::App* cmd = app.add_subcommand(
      "reconstruct",
      "photos -> pairwise inference -> global alignment -> scene.npz/ply/glb, cameras.json, "
      "COLMAP model, depth maps");
  AddModelFlags(*cmd, &args->source, &args->runtime);
  recon::ReconstructOptions& o = args->options;
  AddOptions(*cmd, {OptionSpec{"images", &args->images, "image files"}.Positional().NoDefault(),
                    {"images", &args->images_dir,
                     "a directory: its jpg/jpeg/png/bmp/tif/tiff/webp files, sorted by name"},
                    OptionSpec{"out", &args->out, "output directory"}.Required(),
                    model::SizeOption(&o.size)});
  AddOptions(*cmd, recon::PairingOptionTable(&o));
  AddAlignmentFlags(*cmd, &o, &args->alignment);
  AddOptions(*cmd, {{"save-pairs", &args->save_pairs,
                     "also store every pair's prediction in this .safetensors (for test3r align; "
                     "an existing file only with --overwrite)"},
                    {"save-pairs-images", &args->save_pairs_images,
                     "store the images' pixels in the --save-pairs file too"},
                    {"ttt", &args->ttt,
                     "Test3R: tune visual prompts on the images' triplets before the inference"}});
  AddOptions(*cmd, ttt::TuneOptionTable(&args->tune), "ttt-");
  AddOptions(*cmd, {{"save-prompts", &args->save_prompts, "with --ttt: write the tuned prompts"},
                    {"load-prompts", &args->source.prompts,
                     "use prompts tuned earlier (tune / reconstruct --save-prompts) without "
                     "tuning"}});
  cmd->callback([args] { RunReconstruct(*args); });
}

}  // namespace test3r::cli
