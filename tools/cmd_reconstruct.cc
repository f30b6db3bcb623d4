// test3r reconstruct: photos -> pairwise inference -> global alignment -> exports. Also defines the
// alignment/export pieces that `test3r align` (cmd_align.cc) shares.

#include <sys/resource.h>
#include <torch/torch.h>

#include <chrono>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>

#include "commands.h"
#include "common.h"
#include "test3r/align/scene_graph.h"
#include "test3r/export/exporter.h"
#include "test3r/image/image.h"
#include "test3r/recon/pairs_file.h"
#include "test3r/recon/reconstruct.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r::cli {

// ---- shared with cmd_align.cc (declared there) ----

void AddAlignmentFlags(CLI::App& cmd, recon::ReconstructOptions* o, exporter::ExportOptions* e,
                       std::string* poses_json) {
  align::GlobalAlignOptions& a = o->align;
  cmd.add_option("--niter", a.niter, "global-alignment iterations")->capture_default_str();
  cmd.add_option("--schedule", a.schedule, "learning-rate schedule: cosine or linear")
      ->capture_default_str();
  cmd.add_option("--lr", a.lr, "Adam learning rate")->capture_default_str();
  cmd.add_option("--min-conf-thr", a.min_conf_thr,
                 "confidence threshold of the masks (PnP pixels, exported points)")
      ->capture_default_str();
  cmd.add_option("--focal", o->focal,
                 "known focal in network pixels for every image, not optimised (0 = estimate)")
      ->capture_default_str();
  cmd.add_option("--poses", *poses_json,
                 "known cameras: a cameras.json as written by test3r (poses, K at network size)");
  cmd.add_flag("--clean-depth", o->clean_depth,
               "lower the confidence of points in front of more confident views "
               "(upstream clean_pointcloud)");
  cmd.add_flag("--mask-sky", o->mask_sky, "drop sky pixels (upstream's HSV sky segmentation)");
  cmd.add_option("--cam-size", e->cam_size, "camera frustum depth in scene.glb (0 = automatic)")
      ->capture_default_str();
  cmd.add_option("--colmap-points", e->colmap_max_points,
                 "at most this many points in sparse/0/points3D.txt")
      ->capture_default_str();
}

void ValidateAlignmentFlags(const recon::ReconstructOptions& o) {
  const align::GlobalAlignOptions& a = o.align;
  if (a.schedule != "cosine" && a.schedule != "linear")
    Fail("--schedule ", a.schedule, ": expected cosine or linear");
  if (a.niter < 0) Fail("--niter ", a.niter, ": must be >= 0");
  if (!(a.lr > 0)) Fail("--lr ", a.lr, ": must be > 0");
  if (o.focal < 0) Fail("--focal ", o.focal, ": must be > 0 (or 0 to estimate it)");
}

// Creates the directory and checks that files can be written in it, before any work is done.
void PrepareOutputDir(const std::string& out) {
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec || !fs::is_directory(out)) Fail("cannot create output directory ", out);
  const std::string probe = (fs::path(out) / ".test3r_write_probe").string();
  try {
    WriteFileAtomic(probe, "");
  } catch (const Error&) {
    Fail("output directory ", out, " is not writable");
  }
  fs::remove(probe, ec);
}

double PeakMemoryMb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // kilobytes on Linux
}

// A progress callback that draws a bar with the loss (the caller ends the line).
align::ProgressCallback AlignmentProgress(int niter, std::optional<ProgressBar>* bar) {
  return [niter, bar](int iteration, double loss) {
    if (!*bar) bar->emplace("alignment", niter);
    std::ostringstream s;
    s << "loss " << std::setprecision(6) << loss;
    (*bar)->Update(iteration + 1, s.str());
  };
}

void PrintSceneResult(const align::Scene& scene, bool pair_viewer) {
  if (pair_viewer) {
    std::cout << "alignment: pair viewer (two images, no optimisation)\n";
  } else {
    std::cout << "alignment: " << scene.loss_curve.size() << " iterations, final loss "
              << std::setprecision(8) << scene.final_loss << "\n";
  }
  const at::Tensor f = scene.focals.detach().cpu().to(torch::kFloat64);
  std::cout << "focals (network pixels):";
  for (int64_t i = 0; i < f.size(0); ++i)
    std::cout << " " << std::fixed << std::setprecision(2) << f[i].item<double>();
  std::cout << std::defaultfloat << "\n";
  if (!torch::isfinite(scene.poses_c2w).all().item<bool>() ||
      !torch::isfinite(f).all().item<bool>())
    std::cerr << "warning: the alignment gave non-finite cameras (degenerate predictions, e.g. "
                 "points behind the cameras); the exports hold NaNs\n";
}

void PrintExport(const exporter::ExportSummary& s, const std::string& out) {
  std::cout << "wrote " << s.files.size() << " files to " << out << " (scene.npz, scene.ply "
            << s.points << " points, scene.glb, cameras.json, sparse/0 with " << s.colmap_points
            << " points, depth/, conf/, preview/)\n";
}

void PrintStages(const std::vector<std::pair<std::string, double>>& stages) {
  double total = 0;
  std::cout << "time per stage:\n";
  for (const auto& [name, s] : stages) {
    std::cout << "  " << std::left << std::setw(14) << name << std::right << std::setw(10)
              << FormatSeconds(s) << "\n";
    total += s;
  }
  std::cout << "  " << std::left << std::setw(14) << "total" << std::right << std::setw(10)
            << FormatSeconds(total) << "\n"
            << "peak memory: " << std::fixed << std::setprecision(0) << PeakMemoryMb()
            << " MB (max resident set)\n"
            << std::defaultfloat;
}

namespace {

struct ReconstructArgs {
  ModelSource source;
  model::RuntimeOptions runtime;
  std::vector<std::string> images;
  std::string images_dir;
  std::string out;
  std::string poses;
  std::string save_pairs;
  bool save_pairs_images = false;
  recon::ReconstructOptions options;
  exporter::ExportOptions exports;
  bool ttt = false;  // Test3R test-time training before the inference
  TuneFlags tune;
  std::string save_prompts, load_prompts;
};

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

void RunReconstruct(ReconstructArgs& a) {
  recon::ReconstructOptions& o = a.options;
  if (o.size < 32 || o.size % 16 != 0)
    Fail("--size ", o.size, ": expected 512, 224 or another multiple of 16 (long side)");
  if (a.ttt && !a.load_prompts.empty()) Fail("give --ttt or --load-prompts, not both");
  if (!a.save_prompts.empty() && !a.ttt) Fail("--save-prompts needs --ttt");
  const ttt::TuneOptions tune = ResolveTuneFlags(a.tune);
  if (o.inference.batch_size < 1) Fail("--batch-size ", o.inference.batch_size, ": must be >= 1");
  ValidateAlignmentFlags(o);
  if (!a.images.empty() && !a.images_dir.empty()) Fail("give IMAGES... or --images DIR, not both");
  std::vector<std::string> paths = a.images;
  if (!a.images_dir.empty()) paths = image::ListImages(a.images_dir);
  if (paths.empty()) Fail("no images: give IMAGES... or --images DIR");
  align::MakePairs(static_cast<int>(std::max<size_t>(2, paths.size())), o.scene_graph);  // validate
  model::ApplyThreads(a.runtime);
  model::ResolveDevice(a.runtime);
  model::ResolveDtype(a.runtime);

  // Everything that can fail on the user's input fails before any output is written.
  auto start = Clock::now();
  std::vector<image::Image> images = recon::LoadImages(paths, o.size, o.square_ok);
  if (images.size() == 1) images.push_back(images[0]);  // upstream duplicates a lone image
  if (!a.poses.empty())
    exporter::ApplyKnownCameras(exporter::ReadCamerasJson(a.poses), images, a.poses, &o.align);
  PrepareOutputDir(a.out);
  if (!a.save_pairs.empty()) {
    const fs::path dir = fs::absolute(a.save_pairs).parent_path();
    if (!fs::is_directory(dir))
      Fail("--save-pairs ", a.save_pairs, ": no directory ", dir.string());
  }
  model::Dust3r net = MakeModel(a.source);
  model::PlaceModel(net, a.runtime);
  if (!a.load_prompts.empty()) LoadPromptsInto(net, a.load_prompts);
  const double load = Since(start);

  bool same_size = true;
  for (const auto& im : images)
    same_size = same_size && im.height == images[0].height && im.width == images[0].width;
  std::cout << "images: " << paths.size() << (paths.size() == 1 ? " (duplicated)" : "");
  if (same_size)
    std::cout << ", " << images[0].width << "x" << images[0].height << " at the network";
  else
    std::cout << ", mixed sizes (pairs run one at a time)";
  std::cout << "\n";

  std::optional<ProgressBar> infer_bar, align_bar;
  recon::ReconstructHooks hooks;
  ttt::TuneResult tuned;
  if (a.ttt) hooks.before_inference = TuningHook(tune, &tuned);
  hooks.inference_progress = [&](int done, int total) {
    if (!infer_bar) infer_bar.emplace("inference", total);
    infer_bar->Update(done);
  };
  hooks.after_inference = [&](const recon::ReconstructResult& r) {
    if (infer_bar) std::cerr << "\n";
    std::cout << "pairs: " << r.pairs.size() << " (" << o.scene_graph
              << ", symmetrised); encoder ran " << r.inference.images_encoded << " images in "
              << r.inference.encoder_batches << " batches, decoder " << r.inference.pairs_decoded
              << " pairs in " << r.inference.decoder_batches << " batches\n";
    if (!a.save_pairs.empty()) {
      recon::SavePairs(a.save_pairs, r.predictions, r.images, a.save_pairs_images);
      std::cout << "saved the pair predictions to " << a.save_pairs << "\n";
    }
  };
  hooks.alignment_progress = AlignmentProgress(o.align.niter, &align_bar);
  const recon::ReconstructResult r = recon::ReconstructImages(net, images, o, hooks);
  if (align_bar) std::cerr << "\n";
  PrintSceneResult(r.scene, r.used_pair_viewer);
  if (!a.save_prompts.empty()) {
    model::SavePrompts(a.save_prompts, tuned.prompts);
    std::cout << "wrote the tuned prompts to " << a.save_prompts << "\n";
  }

  start = Clock::now();
  a.exports.min_conf_thr = o.align.min_conf_thr;
  a.exports.pair_viewer = r.used_pair_viewer;
  const exporter::ExportSummary s = exporter::ExportScene(r.scene, r.images, a.out, a.exports);
  const double export_s = Since(start);
  PrintExport(s, a.out);
  PrintStages({{"load", load},
               {"ttt", r.seconds.ttt},
               {"inference", r.seconds.inference},
               {"alignment", r.seconds.alignment},
               {"export", export_s}});
}

}  // namespace

void RegisterReconstruct(CLI::App& app) {
  auto args = std::make_shared<ReconstructArgs>();
  CLI::App* cmd = app.add_subcommand(
      "reconstruct",
      "photos -> pairwise inference -> global alignment -> scene.npz/ply/glb, cameras.json, "
      "COLMAP model, depth maps");
  AddModelFlags(*cmd, &args->source);
  AddRuntimeFlags(*cmd, &args->runtime);
  recon::ReconstructOptions& o = args->options;
  cmd->add_option("images", args->images, "image files");
  cmd->add_option("--images", args->images_dir,
                  "a directory: its jpg/jpeg/png/bmp/tif/tiff/webp files, sorted by name");
  cmd->add_option("--out", args->out, "output directory")->required();
  cmd->add_option("--size", o.size,
                  "512 (long side), 224 (short side, square crop) or another multiple of 16 "
                  "(long side, e.g. 128 for models trained at 128x96)")
      ->capture_default_str();
  cmd->add_option("--scene-graph", o.scene_graph,
                  "complete, swin-K[-noncyclic], logwin-K[-noncyclic], oneref-I")
      ->capture_default_str();
  cmd->add_option("--batch-size", o.inference.batch_size, "pairs per decoder batch")
      ->capture_default_str();
  AddAlignmentFlags(*cmd, &o, &args->exports, &args->poses);
  cmd->add_option("--save-pairs", args->save_pairs,
                  "also store every pair's prediction in this .safetensors (for test3r align)");
  cmd->add_flag("--save-pairs-images", args->save_pairs_images,
                "store the images' pixels in the --save-pairs file too");
  cmd->add_flag("--ttt", args->ttt,
                "Test3R: tune visual prompts on the images' triplets before the inference");
  AddTuneFlags(*cmd, &args->tune, "ttt-");
  cmd->add_option("--save-prompts", args->save_prompts, "with --ttt: write the tuned prompts");
  cmd->add_option("--load-prompts", args->load_prompts,
                  "use prompts tuned earlier (tune / reconstruct --save-prompts) without tuning");
  cmd->callback([args] { RunReconstruct(*args); });
}

void RegisterAlign(CLI::App& app);       // cmd_align.cc
void RegisterBenchScene(CLI::App& app);  // cmd_bench_scene.cc

void RegisterReconstruction(CLI::App& app) {
  RegisterReconstruct(app);
  RegisterAlign(app);
  RegisterBenchScene(app);
}

}  // namespace test3r::cli
