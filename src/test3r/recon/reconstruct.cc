#include "test3r/recon/reconstruct.h"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <iomanip>
#include <sstream>
#include <utility>

#include "test3r/align/clean_pointcloud.h"
#include "test3r/align/scene_graph.h"
#include "test3r/image/exif.h"
#include "test3r/model/runtime.h"
#include "test3r/pose/pair_viewer.h"
#include "test3r/pose/pnp.h"
#include "test3r/recon/sky.h"
#include "test3r/util/error.h"
#include "test3r/util/finite.h"
#include "test3r/util/progress.h"

namespace test3r::recon {

namespace {

using Clock = std::chrono::steady_clock;

int NumImages(const std::vector<align::Edge>& edges) {
  int n = 0;
  for (const auto& [i, j] : edges) n = std::max({n, i + 1, j + 1});
  return n;
}

// Exactly the pairs (0, 1) and (1, 0): what upstream's demo hands to the PairViewer.
bool IsOnePair(const std::vector<align::Edge>& e) {
  return e.size() == 2 && e[0].first == e[1].second && e[0].second == e[1].first &&
         std::min(e[0].first, e[0].second) == 0 && std::max(e[0].first, e[0].second) == 1;
}

// The optimiser's options with every default of the pipeline applied: OpenCV's PnP (upstream's),
// known cameras, a known focal.
align::GlobalAlignOptions AlignmentOptions(const ReconstructOptions& o,
                                           const std::vector<image::Image>& images,
                                           int num_images) {
  align::GlobalAlignOptions ga = o.align;
  if (!ga.pnp) ga.pnp = pose::OpenCvPnpSolver();
  if (o.known_cameras) ApplyKnownCameras(*o.known_cameras, images, &ga);
  if (o.focal > 0 && !ga.known_focals.defined())
    ga.known_focals = torch::full({num_images}, o.focal, torch::kFloat64);
  return ga;
}

// The priors into the optimiser's options: every image fixed is a known focal (as --focal),
// otherwise initial values (fixed or not) for the images that have one.
void ApplyFocalPriors(const std::vector<double>& priors, bool fixed, int num_images,
                      align::GlobalAlignOptions* ga) {
  if (priors.empty() || ga->known_focals.defined()) return;
  if (static_cast<int>(priors.size()) != num_images)
    Fail("focal priors: ", priors.size(), " images for ", num_images, " scene views");
  if (std::none_of(priors.begin(), priors.end(), [](double f) { return f > 0; })) return;
  const at::Tensor f = torch::tensor(priors, torch::kFloat64);
  if (fixed && std::all_of(priors.begin(), priors.end(), [](double v) { return v > 0; })) {
    ga->known_focals = f;
  } else {
    ga->focal_priors = f;
    ga->fix_focal_priors = fixed;
  }
}

// The storage of the pair predictions: options.pair_storage, except float32 for the one pair the
// pair viewer takes (nothing to save there).
align::PairStorage PairStorageFor(const ReconstructOptions& o, const std::vector<align::Edge>& e) {
  return IsOnePair(e) ? align::PairStorage::kFloat32 : align::ParsePairStorage(o.pair_storage);
}

align::Scene Align(const align::PairPredictions& predictions,
                   const std::vector<image::Image>& images, const ReconstructOptions& o,
                   const align::GlobalAlignOptions& ga, const align::ProgressCallback& progress,
                   bool* used_pair_viewer) {
  const bool known =
      ga.known_poses.defined() || ga.known_focals.defined() || ga.focal_priors.defined();
  align::Scene scene;
  *used_pair_viewer = o.pair_viewer_for_two && !known && IsOnePair(predictions.edges);
  if (*used_pair_viewer) {
    pose::PairViewerOptions viewer;
    viewer.min_conf_thr = ga.min_conf_thr;
    scene = pose::PairViewer(predictions, viewer).scene;
  } else {
    scene = align::GlobalAlign(predictions, ga, progress);
  }
  if (o.clean_depth) align::CleanPointcloud(scene, ga.min_conf_thr);
  if (o.mask_sky) {
    for (size_t i = 0; i < scene.conf.size() && i < images.size(); ++i) {
      if (!images[i].rgb.defined()) continue;
      const at::Tensor sky = SegmentSky(images[i].rgb).to(scene.conf[i].device());
      if (sky.sizes() != scene.conf[i].sizes())
        Fail("mask_sky: image ", i, " is ", images[i].rgb.sizes(), " but its scene view is ",
             scene.conf[i].sizes());
      scene.conf[i] = scene.conf[i].masked_fill(sky, 0.0);
      scene.masks[i] = scene.conf[i] > ga.min_conf_thr;
    }
  }
  return scene;
}

}  // namespace

void ReconstructOptions::Validate() const {
  ReconstructOptions copy = *this;
  OptionTable table = AlignmentOptionTable(&copy, /*scene=*/true);
  Append(&table, PairingOptionTable(&copy));
  table.push_back(model::SizeOption(&copy.size));
  CheckRanges(table);
  if (align.schedule != "cosine" && align.schedule != "linear")
    FailOption("align.schedule", align.schedule, "expected cosine or linear");
  if (!focal_prior.empty() && focal_prior != "none" && focal_prior != "exif")
    FailOption("focal_prior", focal_prior, "expected exif or none");
  const bool prior = focal_prior == "exif";
  if (prior && focal > 0) FailOption("focal_prior", focal_prior, "give it or a focal, not both");
  if (focal_fixed && !prior) FailOption("focal_fixed", "true", "needs a focal prior (exif)");
  if (pair_storage != "compact" && pair_storage != "float32")
    FailOption("pair_storage", pair_storage, "expected compact or float32");
}

std::vector<double> FocalPriors(const std::vector<image::Image>& images,
                                const ReconstructOptions& o, std::vector<std::string>* notes) {
  if (o.focal_prior != "exif") return {};
  std::vector<double> priors;
  for (const image::Image& im : images) {
    std::string why;
    const std::optional<double> f = image::ExifFocalInNetworkPixels(im, &why);
    priors.push_back(f.value_or(0.0));
    const std::string name = im.path.empty() ? "an image without a file" : im.path;
    std::ostringstream line;
    if (f) {
      line << "focal prior: " << name << ": " << std::fixed << std::setprecision(2) << *f
           << " network pixels from EXIF" << (o.focal_fixed ? " (fixed)" : "");
    } else {
      line << "focal prior: " << name << ": " << why << "; its focal is estimated";
    }
    if (notes) notes->push_back(line.str());
  }
  return priors;
}

image::Resize NetworkInput(const model::ModelConfig& config, int size, bool square_ok) {
  const model::InputSize input = config.Input(size);
  return {input.size, input.patch_size, square_ok};
}

std::vector<image::Image> LoadImages(const std::vector<std::string>& paths,
                                     const image::Resize& resize) {
  if (paths.empty()) Fail("no images to load");
  std::vector<image::Image> images;
  images.reserve(paths.size());
  for (const auto& p : paths) images.push_back(image::LoadImage(p, resize));
  return images;
}

nlohmann::json DescribeRun(const ReconstructResult& r, const ReconstructOptions& o) {
  nlohmann::json j;
  j["images"] = r.images.size();
  if (!r.images.empty()) {
    j["network size"] =
        std::to_string(r.images[0].width) + "x" + std::to_string(r.images[0].height);
  }
  j["pairs"] = r.pairs.size();
  j["scene graph"] = r.scene_graph.empty() ? o.scene_graph : r.scene_graph;
  if (r.used_pair_viewer) {
    j["alignment"] = "pair viewer";
  } else {
    j["alignment"] = {{"iterations", r.scene.loss_curve.size()},
                      {"final loss", r.scene.final_loss},
                      {"schedule", o.align.schedule},
                      {"lr", o.align.lr}};
  }
  j["confidence threshold"] = o.align.min_conf_thr;
  j["seconds"] = {{"load", r.seconds.load},
                  {"test3r", r.seconds.ttt},
                  {"inference", r.seconds.inference},
                  {"alignment", r.seconds.alignment}};
  if (r.tuning && o.ttt) {
    j["test3r"] = {{"prompts", model::ToString(o.ttt->variant)},
                   {"loss", ttt::ToString(o.ttt->loss)},
                   {"prompt length", o.ttt->prompt_length},
                   {"lr", o.ttt->lr},
                   {"epochs", o.ttt->epochs},
                   {"triplets", r.tuning->num_triplets},
                   {"consistency before", r.tuning->consistency_before},
                   {"consistency after", r.tuning->consistency_after}};
  }
  return j;
}

namespace {

// The pairs of the result's (resolved) scene graph, symmetrised; errors name --scene-graph.
std::vector<align::Edge> MakeScenePairs(const ReconstructResult& r, const ReconstructOptions& o,
                                        const align::ImageSimilarity* similarity) {
  std::vector<align::Edge> pairs;
  try {
    pairs =
        align::MakePairs(static_cast<int>(r.images.size()), r.scene_graph, true, "", similarity);
  } catch (const OptionError&) {
    throw;
  } catch (const Error& e) {
    FailOption("scene_graph", o.scene_graph, e.what());
  }
  if (pairs.empty()) FailOption("scene_graph", o.scene_graph, "gives no pairs");
  // Upstream's cyclic windows as wide as the scene pair an image with itself, which the
  // alignment cannot use.
  for (const align::Edge& e : pairs)
    if (e.first == e.second)
      FailOption("scene_graph", o.scene_graph, "pairs image ", e.first, " with itself on ",
                 r.images.size(), " images (use a window smaller than the number of images)");
  return pairs;
}

}  // namespace

ReconstructResult Reconstruct(model::Dust3r* net, SceneInput input, const ReconstructOptions& o,
                              const ReconstructHooks& hooks) {
  o.Validate();
  const int sources = !input.paths.empty() + input.predictions.has_value() +
                      (!input.images.empty() && !input.predictions);
  if (sources != 1) Fail("reconstruct: give image files, images or pair predictions (one of them)");
  // A lone image is duplicated as upstream does, but Test3R's triplets need two real views.
  if (o.ttt && !input.predictions)
    ttt::CheckTuningImages(std::max(input.paths.size(), input.images.size()));
  ReconstructResult r;
  auto start = Clock::now();
  if (input.predictions) {
    if (o.ttt) Fail("Test3R needs the network; saved pair predictions cannot be tuned");
    r.predictions = std::move(*input.predictions);
    r.predictions.Store(PairStorageFor(o, r.predictions.edges));
    r.pairs = r.predictions.edges;
    r.images = std::move(input.images);
  } else {
    if (net == nullptr) Fail("reconstruct: images need a network");
    if (!input.paths.empty())
      input.images = LoadImages(input.paths, NetworkInput((*net)->config(), o.size, o.square_ok));
    if (input.images.size() == 1) input.images.push_back(input.images[0]);  // as upstream
    r.images = std::move(input.images);
    r.scene_graph = align::ResolveSceneGraph(o.scene_graph, static_cast<int>(r.images.size()));
    // A retrieval graph needs the encodings: its pairs are made once the network has run on the
    // images, after every other input check.
    if (!align::NeedsSimilarity(r.scene_graph)) r.pairs = MakeScenePairs(r, o, nullptr);
  }
  r.seconds.load = SecondsSince(start);
  // Everything about the inputs is checked before the network runs.
  const int n = input.predictions ? NumImages(r.pairs) : static_cast<int>(r.images.size());
  align::GlobalAlignOptions ga = AlignmentOptions(o, r.images, n);
  if (o.focal_prior == "exif") {
    if (static_cast<int>(r.images.size()) != n)
      FailOption("focal_prior", o.focal_prior, "needs the images' files (", r.images.size(),
                 " images described for ", n, " scene views)");
    r.focal_priors = FocalPriors(r.images, o, &r.focal_notes);
    ApplyFocalPriors(r.focal_priors, o.focal_fixed, n, &ga);
  }

  if (!input.predictions) {
    model::Dust3r& model = *net;
    InferenceOptions inference = o.inference;
    std::vector<at::Tensor> tensors;
    for (const auto& im : r.images) tensors.push_back(im.tensor);
    // The retrieval graph's encodings are those of the inference when no tuning comes between.
    std::vector<model::Encoded> encoded;
    start = Clock::now();
    if (align::NeedsSimilarity(r.scene_graph)) {
      encoded = EncodeImages(model, tensors, inference, &r.inference);
      const align::ImageSimilarity similarity = ImageSimilarities(encoded);
      r.pairs = MakeScenePairs(r, o, &similarity);
      if (o.ttt) encoded.clear();
    }
    r.seconds.inference = SecondsSince(start);

    start = Clock::now();
    if (o.ttt) {
      const c10::Device device = model::ModelDevice(model);
      std::vector<at::Tensor> on_device;
      for (const auto& im : r.images) on_device.push_back(im.tensor.to(device));
      ttt::TuneOptions tune = *o.ttt;
      // A sparse graph's triplets come from the graph (both sources adjacent to ref); the
      // complete graph keeps the paper's rule.
      if (r.scene_graph != "complete")
        tune.triplets.neighbours = align::Neighbours(static_cast<int>(r.images.size()), r.pairs);
      r.tuning = ttt::Tune(model, on_device, tune, hooks.ttt_progress);
    }
    r.seconds.ttt = SecondsSince(start);

    start = Clock::now();
    inference.storage = PairStorageFor(o, r.pairs);
    r.predictions = encoded.empty() ? InferPairs(model, tensors, r.pairs, inference, &r.inference,
                                                 hooks.inference_progress)
                                    : DecodePairs(model, encoded, r.pairs, inference, &r.inference,
                                                  hooks.inference_progress);
    r.seconds.inference += SecondsSince(start);
    if (hooks.after_inference) hooks.after_inference(r);
  }

  start = Clock::now();
  r.scene = Align(r.predictions, r.images, o, ga, hooks.alignment_progress, &r.used_pair_viewer);
  r.seconds.alignment = SecondsSince(start);
  // Degenerate predictions (points behind the cameras) or too high a learning rate: an error, not
  // NaN in the exports.
  const std::string diverged =
      "global alignment diverged (degenerate predictions or too high an lr): ";
  CheckFinite(r.scene.poses_c2w, diverged + "camera poses");
  CheckFinite(r.scene.focals, diverged + "focals");
  for (size_t i = 0; i < r.scene.depthmaps.size(); ++i)
    CheckFinite(r.scene.depthmaps[i], diverged + "depth map of image " + std::to_string(i));
  return r;
}

OptionTable AlignmentOptionTable(ReconstructOptions* o, bool scene) {
  align::GlobalAlignOptions& a = o->align;
  OptionTable t{
      OptionSpec{"niter", &a.niter, "global-alignment iterations", "align.niter"}.Range(0, 1000000),
      {"schedule", &a.schedule, "learning-rate schedule: cosine or linear", "align.schedule"},
      OptionSpec{"lr", &a.lr, "Adam learning rate", "align.lr"}.Above(0, 10),
      OptionSpec{"focal", &o->focal,
                 "known focal in network pixels for every image, not optimised (0 = estimate)"}
          .Range(0, 1e6),
      {"focal-prior", &o->focal_prior,
       "exif: start each image's focal from its EXIF focal length (35 mm equivalent, or focal "
       "and sensor resolution); images without one are estimated",
       "focal_prior"},
      {"focal-fixed", &o->focal_fixed,
       "with --focal-prior: keep the prior focals fixed instead of optimising them",
       "focal_fixed"}};
  if (!scene) return t;
  Append(&t, {OptionSpec{"min-conf-thr", &a.min_conf_thr,
                         "confidence threshold of the masks (PnP pixels, exported points)",
                         "align.min_conf_thr"}
                  .Range(0, 1e6),
              {"clean-depth", &o->clean_depth,
               "lower the confidence of points in front of more confident views (upstream "
               "clean_pointcloud)"},
              {"mask-sky", &o->mask_sky, "drop sky pixels (upstream's HSV sky segmentation)"},
              {"pair-storage", &o->pair_storage,
               "how the pair predictions are held until aligned: compact (float16 points, "
               "bfloat16 confidences: 8 bytes per pixel and view) or float32 (16)",
               "pair_storage"}});
  return t;
}

OptionTable PairingOptionTable(ReconstructOptions* o) {
  return {{"scene-graph", &o->scene_graph,
           "auto (complete up to 16 images, else swin-2-noncyclic+retrieval-4), complete, "
           "swin-K[-noncyclic], logwin-K[-noncyclic], oneref-I, retrieval-K, A+B (union)",
           "scene_graph"},
          OptionSpec{"batch-size", &o->inference.batch_size, "pairs per decoder batch",
                     "inference.batch_size"}
              .Range(1, 1024)};
}

std::string DescribeScene(const align::Scene& scene, bool pair_viewer) {
  std::ostringstream s;
  if (pair_viewer)
    s << "alignment: pair viewer (two images, no optimisation)\n";
  else
    s << "alignment: " << scene.loss_curve.size() << " iterations, final loss "
      << std::setprecision(8) << scene.final_loss << "\n";
  const at::Tensor f = scene.focals.detach().cpu().to(torch::kFloat64);
  s << "focals (network pixels):";
  for (int64_t i = 0; i < f.size(0); ++i)
    s << " " << std::fixed << std::setprecision(2) << f[i].item<double>();
  s << "\n";
  return s.str();
}

std::string DescribeInference(const ReconstructResult& r, const ReconstructOptions& o,
                              size_t inputs) {
  std::ostringstream s;
  bool same_size = true;
  for (const auto& im : r.images)
    same_size = same_size && im.height == r.images[0].height && im.width == r.images[0].width;
  s << "images: " << inputs << (inputs == 1 ? " (duplicated)" : "");
  if (same_size)
    s << ", " << r.images[0].width << "x" << r.images[0].height << " at the network\n";
  else
    s << ", mixed sizes (pairs run one at a time)\n";
  for (size_t k = 0; k < r.focal_notes.size() && k < inputs; ++k) s << r.focal_notes[k] << "\n";
  if (r.tuning) s << ttt::DescribeTuning(*r.tuning, *o.ttt);
  s << "pairs: " << r.pairs.size() << " (" << r.scene_graph
    << (r.scene_graph != o.scene_graph ? " for " + o.scene_graph : std::string())
    << ", symmetrised); encoder ran " << r.inference.images_encoded << " images in "
    << r.inference.encoder_batches << " batches, decoder " << r.inference.pairs_decoded
    << " pairs in " << r.inference.decoder_batches << " batches\n";
  return s.str();
}

}  // namespace test3r::recon
