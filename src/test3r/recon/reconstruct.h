#pragma once

// Images to an aligned scene, the way upstream's demo does it (dust3r/demo.py
// get_reconstructed_scene): load the images, make the pairs of the scene graph, run the network on
// every pair (encoder cache), align (pair viewer for two images, global aligner otherwise), then
// the optional clean-up of the demo (clean_pointcloud, mask_sky).

#include <ATen/core/Tensor.h>

#include <functional>
#include <string>
#include <vector>

#include "test3r/align/global_aligner.h"
#include "test3r/image/image.h"
#include "test3r/model/dust3r.h"
#include "test3r/recon/inference.h"
#include "test3r/ttt/tuner.h"

namespace test3r::recon {

// The defaults of every stage (upstream's demo + inference + global_aligner); the CLI prints them.
struct ReconstructOptions {
  int size = 512;                        // 512 (long side) or 224 (short side, square crop)
  bool square_ok = false;                // keep square images square at 512 (upstream square_ok)
  std::string scene_graph = "complete";  // align::MakePairs; always symmetrised
  InferenceOptions inference;            // batch_size 8
  align::GlobalAlignOptions align;       // niter 300, lr 0.01, cosine, min_conf_thr 3, mst, ...
  // Use the pair viewer (no optimisation) for two images, as the demo does; it is skipped when
  // poses or focals are known (the optimiser is the one that uses them).
  bool pair_viewer_for_two = true;
  // Known focal (network pixels) for every image, not optimised; 0 = estimated. Ignored where
  // align.known_focals is set.
  double focal = 0;
  bool clean_depth = false;  // upstream clean_pointcloud (tol 0.001, bad_conf 0) after alignment
  bool mask_sky = false;     // upstream mask_sky: confidence 0 on SegmentSky pixels
};

struct ReconstructResult;

// Callbacks; none is required.
struct ReconstructHooks {
  // Runs after the images are loaded and before the pairwise inference, e.g. test-time training of
  // the model's prompts on these images (Test3R).
  std::function<void(model::Dust3r&, const std::vector<image::Image>&)> before_inference;
  InferenceProgress inference_progress;
  // Runs after the inference and before the alignment (result.images, pairs, predictions and
  // inference are set), e.g. to save the predictions.
  std::function<void(const ReconstructResult&)> after_inference;
  align::ProgressCallback alignment_progress;
};

struct StageSeconds {
  double load = 0;  // image loading (0 when the images were given)
  double ttt = 0;   // before_inference
  double inference = 0;
  double alignment = 0;  // alignment + clean-up
};

struct ReconstructResult {
  align::Scene scene;                // on the model's device
  std::vector<image::Image> images;  // one per scene image (a single input image appears twice)
  std::vector<align::Edge> pairs;
  align::PairPredictions predictions;  // what the network predicted for every pair
  InferenceStats inference;
  bool used_pair_viewer = false;
  StageSeconds seconds;
};

// A before_inference hook that runs Test3R's test-time training on the scene's images (fresh
// prompts for every scene); the tuned prompts stay in the model for the inference and the tuning
// result goes to *result (may be null).
std::function<void(model::Dust3r&, const std::vector<image::Image>&)> TestTimeTrainingHook(
    const ttt::TuneOptions& options, ttt::TuneResult* result,
    const ttt::TuneProgress& progress = {});

// image::LoadImage for every path (errors name the file).
std::vector<image::Image> LoadImages(const std::vector<std::string>& paths, int size,
                                     bool square_ok = false, int patch_size = 16);

// Aligns predictions the way Reconstruct does (pair viewer or global aligner, then clean_depth and
// mask_sky; mask_sky needs the images' rgb and is skipped for images without it). `images` may be
// empty (no sky masking). The global aligner gets OpenCV's PnP when options.align.pnp is unset.
align::Scene AlignPredictions(const align::PairPredictions& predictions,
                              const std::vector<image::Image>& images,
                              const ReconstructOptions& options,
                              const align::ProgressCallback& progress = {},
                              bool* used_pair_viewer = nullptr);

// The whole pipeline on already loaded images (a single image is duplicated as upstream does).
ReconstructResult ReconstructImages(model::Dust3r& net, std::vector<image::Image> images,
                                    const ReconstructOptions& options,
                                    const ReconstructHooks& hooks = {});
// LoadImages(paths, options.size, ...) then ReconstructImages.
ReconstructResult Reconstruct(model::Dust3r& net, const std::vector<std::string>& paths,
                              const ReconstructOptions& options,
                              const ReconstructHooks& hooks = {});

}  // namespace test3r::recon
