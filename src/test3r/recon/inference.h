#pragma once

// Pairwise inference over a scene graph (upstream dust3r/inference.py inference()), with an encoder
// cache: every image goes through the encoder once per pass, then the decoder and both heads run
// per pair, batched.

#include <ATen/core/Tensor.h>

#include <functional>
#include <vector>

#include "test3r/align/pair_predictions.h"
#include "test3r/align/scene_graph.h"
#include "test3r/model/dust3r.h"

namespace test3r::recon {

struct InferenceOptions {
  // Pairs per decoder batch (upstream inference(batch_size=8)); images of different sizes force 1
  // as upstream does. Also bounds the encoder batch (2 x batch_size images, like upstream's
  // symmetrised encoder batch).
  int batch_size = 8;
  // TuneMallocForTensorLoops (util/memory.h, glibc): keep freed large blocks instead of returning
  // them to the OS and page-faulting them in again for the next batch (as the global aligner does).
  bool tune_malloc = true;
  // How the predictions are returned: float32 (the network's values) or compact (float16 points,
  // bfloat16 confidences, converted per decoder batch; align::PairStorage).
  align::PairStorage storage = align::PairStorage::kFloat32;
};

// What a pass did: tests and the benchmark check images_encoded == number of distinct images.
struct InferenceStats {
  int images_encoded = 0;   // images that went through the encoder
  int encoder_batches = 0;  // encoder calls
  int pairs_decoded = 0;
  int decoder_batches = 0;  // decoder (+ heads) calls
  double encoder_seconds = 0;
  double decoder_seconds = 0;  // decoder + heads + copies
};

// Called after every decoder batch with the pairs done so far and the total.
using InferenceProgress = std::function<void(int done, int total)>;

struct PairStageSeconds {
  double encoder = 0, decoder = 0, heads = 0;
};

// One pair the way upstream's model(view1, view2) runs it (same-size views encoded as one batch of
// two), without autograd, on the model's device; with `seconds`, the time of each stage.
model::PairOutput InferPair(model::Dust3r& net, const at::Tensor& image1, const at::Tensor& image2,
                            PairStageSeconds* seconds = nullptr);

// images: one [1, 3, H, W] (or [3, H, W]) tensor per image, normalised as image::Image::tensor;
// they are moved to the model's device. Tensors sharing storage (a duplicated single image) are
// encoded once. Edges index `images`. The predictions are on the model's device in
// options.storage (float32 unless asked), in the order of `edges`. Runs without autograd.
align::PairPredictions InferPairs(model::Dust3r& net, const std::vector<at::Tensor>& images,
                                  const std::vector<align::Edge>& edges,
                                  const InferenceOptions& options = {},
                                  InferenceStats* stats = nullptr,
                                  const InferenceProgress& progress = {});

// The two passes of InferPairs, for a caller that needs the encodings in between (the retrieval
// graph is made from them): every distinct image encoded once (a duplicated image shares its
// encoding), then the decoder and heads over `edges`, which index `encoded`.
std::vector<model::Encoded> EncodeImages(model::Dust3r& net, const std::vector<at::Tensor>& images,
                                         const InferenceOptions& options = {},
                                         InferenceStats* stats = nullptr);
align::PairPredictions DecodePairs(model::Dust3r& net, const std::vector<model::Encoded>& encoded,
                                   const std::vector<align::Edge>& edges,
                                   const InferenceOptions& options = {},
                                   InferenceStats* stats = nullptr,
                                   const InferenceProgress& progress = {});

// The retrieval graphs' image similarities: a global descriptor per image, the normalised mean of
// its unit-length encoder tokens (no extra model, no extra pass), and their cosines.
align::ImageSimilarity ImageSimilarities(const std::vector<model::Encoded>& encoded);

// The same predictions the way upstream computes them: the whole network per batch of pairs, so
// both images of every pair are encoded again (2 x pairs encoder images). For the benchmark and
// for tests of the cache.
align::PairPredictions InferPairsNaive(model::Dust3r& net, const std::vector<at::Tensor>& images,
                                       const std::vector<align::Edge>& edges,
                                       const InferenceOptions& options = {},
                                       InferenceStats* stats = nullptr);

}  // namespace test3r::recon
