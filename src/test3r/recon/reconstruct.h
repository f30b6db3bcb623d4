#pragma once

// Images (or saved pair predictions) to an aligned scene, the way upstream's demo does it
// (dust3r/demo.py get_reconstructed_scene): load the images at the model's input size, optionally
// tune Test3R prompts on them, make the pairs of the scene graph, run the network on every pair
// (encoder cache), align (pair viewer for two images, global aligner with OpenCV's PnP otherwise),
// then the optional clean-up of the demo (clean_pointcloud, mask_sky). This is the one place that
// makes those choices; reconstruct, align, demo and eval all come through Reconstruct().

#include <ATen/core/Tensor.h>

#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "test3r/align/global_aligner.h"
#include "test3r/image/image.h"
#include "test3r/model/dust3r.h"
#include "test3r/recon/inference.h"
#include "test3r/recon/known_cameras.h"
#include "test3r/ttt/tuner.h"
#include "test3r/util/options.h"

namespace test3r::recon {

// The defaults of every stage (upstream's demo + inference + global_aligner); the CLI prints them.
struct ReconstructOptions {
  int size = 0;                      // network input: 0 = the model's own (ModelConfig::Input)
  bool square_ok = false;            // keep square images square (upstream square_ok)
  std::string scene_graph = "auto";  // align::MakePairs (auto: ResolveSceneGraph); symmetrised
  InferenceOptions inference;        // batch_size 8 (its storage is pair_storage's)
  // How the pair predictions are held from the inference to the end of the global alignment
  // (align::PairStorage): "compact" (float16 points, bfloat16 confidences, 8 bytes per pixel and
  // view) or "float32" (16 bytes). The pair viewer's one pair stays float32.
  std::string pair_storage = "compact";
  align::GlobalAlignOptions align;  // niter 300, lr 0.01, cosine, min_conf_thr 3, mst, ...
  // Use the pair viewer (no optimisation) for two images, as the demo does; it is skipped when
  // poses or focals are known (the optimiser is the one that uses them).
  bool pair_viewer_for_two = true;
  // Known focal (network pixels) for every image, not optimised; 0 = estimated. Ignored where
  // known_cameras or align.known_focals are set.
  double focal = 0;
  // "exif": each image's EXIF focal length (image::ExifFocalInNetworkPixels) initialises its focal,
  // or with focal_fixed fixes it; images without one are estimated as usual (one note each in
  // ReconstructResult::focal_notes). "" or "none": every focal is estimated. Not with `focal`.
  std::string focal_prior;
  bool focal_fixed = false;
  bool clean_depth = false;  // upstream clean_pointcloud (tol 0.001, bad_conf 0) after alignment
  bool mask_sky = false;     // upstream mask_sky: confidence 0 on SegmentSky pixels
  // Test3R: fresh prompts tuned on the scene's images before the inference; they stay in the
  // model afterwards (the result holds them too).
  std::optional<ttt::TuneOptions> ttt;
  // Poses, focals and principal points known for every image (ReadCamerasJson).
  std::optional<KnownCameras> known_cameras;

  // OptionError (library names: size, scene_graph, focal, align.niter, ...) for a bad value.
  void Validate() const;
};

// The global optimiser's options (niter, schedule, lr, focal); with `scene`, also those of a full
// reconstruction's masks and clean-up (min-conf-thr, clean-depth, mask-sky).
OptionTable AlignmentOptionTable(ReconstructOptions* options, bool scene);
// How images are paired and batched (scene-graph, batch-size).
OptionTable PairingOptionTable(ReconstructOptions* options);

// What a scene is reconstructed from: exactly one of image files, prepared images, or saved pair
// predictions (then `images` optionally describes the views: paths, sizes, pixels for colours).
struct SceneInput {
  std::vector<std::string> paths;
  std::vector<image::Image> images;
  std::optional<align::PairPredictions> predictions;
};

struct ReconstructResult;

// Callbacks; none is required.
struct ReconstructHooks {
  ttt::TuneProgress ttt_progress;
  InferenceProgress inference_progress;
  // Runs after the inference and before the alignment (images, pairs, predictions and inference
  // are set), e.g. to save the predictions.
  std::function<void(const ReconstructResult&)> after_inference;
  align::ProgressCallback alignment_progress;
};

struct StageSeconds {
  double load = 0;  // image loading (0 when the images were given)
  double ttt = 0;
  double inference = 0;
  double alignment = 0;  // alignment + clean-up
};

struct ReconstructResult {
  align::Scene scene;                // on the model's device
  std::vector<image::Image> images;  // one per scene image (a single input image appears twice)
  std::string scene_graph;           // the graph made (options.scene_graph with "auto" resolved)
  std::vector<align::Edge> pairs;
  align::PairPredictions predictions;  // what the network predicted for every pair
  InferenceStats inference;
  std::optional<ttt::TuneResult> tuning;  // with options.ttt
  bool used_pair_viewer = false;
  StageSeconds seconds;
  // With options.focal_prior: the prior of every scene image in network pixels (0 = none) and
  // one line per image saying where its focal came from.
  std::vector<double> focal_priors;
  std::vector<std::string> focal_notes;
};

// The network input for a model: ModelConfig::Input(size) as image::Resize.
image::Resize NetworkInput(const model::ModelConfig& config, int size = 0, bool square_ok = false);

// image::LoadImage for every path (errors name the file).
std::vector<image::Image> LoadImages(const std::vector<std::string>& paths,
                                     const image::Resize& resize);

// The run's numbers, e.g. for the viewer's panel: images and their network size, the alignment
// (pair viewer, or iterations and final loss), seconds per stage, Test3R's settings and
// consistency before and after.
nlohmann::json DescribeRun(const ReconstructResult& result, const ReconstructOptions& options);
// "alignment: N iterations, final loss L" (or the pair viewer) and the focals, one per line; a
// warning line when the cameras are not finite.
std::string DescribeScene(const align::Scene& scene, bool pair_viewer);
// What the inference ran on `inputs` images: their size, the tuning, pairs, encoder and decoder
// batches.
std::string DescribeInference(const ReconstructResult& result, const ReconstructOptions& options,
                              size_t inputs);

// The focal priors of `images` (options.focal_prior), as Reconstruct applies them: the values
// in network pixels (0 = none) and the notes. Errors name the file (an absurd EXIF focal).
std::vector<double> FocalPriors(const std::vector<image::Image>& images,
                                const ReconstructOptions& options, std::vector<std::string>* notes);

// The whole pipeline. `net` may be null only for saved predictions. A single image is duplicated
// as upstream does. Nothing is written to disk.
ReconstructResult Reconstruct(model::Dust3r* net, SceneInput input,
                              const ReconstructOptions& options,
                              const ReconstructHooks& hooks = {});

}  // namespace test3r::recon
