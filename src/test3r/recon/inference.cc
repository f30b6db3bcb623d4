#include "test3r/recon/inference.h"

#include <torch/torch.h>

#include <chrono>
#include <map>
#include <utility>

#include "test3r/model/runtime.h"
#include "test3r/util/error.h"
#include "test3r/util/finite.h"
#include "test3r/util/memory.h"
#include "test3r/util/progress.h"

namespace test3r::recon {

namespace {

using Clock = std::chrono::steady_clock;

at::Tensor As4d(const at::Tensor& image, size_t index) {
  if (image.dim() == 3) return image.unsqueeze(0);
  if (image.dim() == 4 && image.size(0) == 1) return image;
  Fail("image ", index, ": expected a [1, 3, H, W] or [3, H, W] tensor, got ", image.sizes());
}

// The checks shared by the whole pass and its decoder half (DecodePairs).
void CheckPairs(const std::vector<align::Edge>& edges, int num_images,
                const InferenceOptions& options) {
  if (options.batch_size < 1)
    FailOption("inference.batch_size", options.batch_size, "must be >= 1");
  for (const auto& [i, j] : edges) {
    if (i < 0 || j < 0 || i >= num_images || j >= num_images || i == j)
      Fail("inference: bad pair (", i, ", ", j, ") for ", num_images, " images");
  }
}

void CheckInputs(const std::vector<at::Tensor>& images, const std::vector<align::Edge>& edges,
                 const InferenceOptions& options) {
  if (images.empty()) Fail("inference: no images");
  const int n = static_cast<int>(images.size());
  for (int i = 0; i < n; ++i)
    if (!images[i].defined()) Fail("inference: image ", i, " is an undefined tensor");
  CheckPairs(edges, n, options);
}

// A NaN or Inf out of the network (weights or prompts that overflow) is an Error naming the pair,
// not NaN cameras later.
void CheckFiniteOutput(const at::Tensor& pts3d, const at::Tensor& conf, const std::string& what) {
  CheckFinite(pts3d, "inference: " + what + " pts3d");
  if (conf.defined()) CheckFinite(conf, "inference: " + what + " confidence");
}

bool SameShape(const at::Tensor& a, const at::Tensor& b) {
  return a.size(-2) == b.size(-2) && a.size(-1) == b.size(-1);
}

bool AllSameShape(const std::vector<at::Tensor>& images) {
  for (const auto& im : images)
    if (!SameShape(im, images[0])) return false;
  return true;
}

// Appends the per-pair slices of one decoder batch (the batch's device) in `storage`, after
// checking that they are finite (the compact points are clamped).
void AppendBatch(const model::HeadOutput& h1, const model::HeadOutput& h2,
                 align::PairStorage storage, align::PairPredictions* out) {
  const int64_t b = h1.pts3d.size(0);
  const bool compact = storage == align::PairStorage::kCompact;
  if (!h1.conf.defined() || !h2.conf.defined())
    Fail("inference: the model has no confidence output (conf_mode), which alignment needs");
  for (int64_t k = 0; k < b; ++k) {
    const align::Edge& edge = out->edges[out->pts3d_i.size()];
    const std::string pair =
        "pair (" + std::to_string(edge.first) + ", " + std::to_string(edge.second) + ")";
    CheckFiniteOutput(h1.pts3d[k], h1.conf[k], pair + " first image");
    CheckFiniteOutput(h2.pts3d[k], h2.conf[k], pair + " second image");
    if (compact) {
      out->pts3d_i.push_back(align::CompactPoints(h1.pts3d[k]));
      out->conf_i.push_back(align::CompactConfidence(h1.conf[k]));
      out->pts3d_j.push_back(align::CompactPoints(h2.pts3d[k]));
      out->conf_j.push_back(align::CompactConfidence(h2.conf[k]));
    } else {
      out->pts3d_i.push_back(h1.pts3d[k].to(torch::kFloat32).contiguous());
      out->conf_i.push_back(h1.conf[k].to(torch::kFloat32).contiguous());
      out->pts3d_j.push_back(h2.pts3d[k].to(torch::kFloat32).contiguous());
      out->conf_j.push_back(h2.conf[k].to(torch::kFloat32).contiguous());
    }
  }
}

}  // namespace

model::PairOutput InferPair(model::Dust3r& net, const at::Tensor& image1, const at::Tensor& image2,
                            PairStageSeconds* seconds) {
  torch::NoGradGuard no_grad;
  const c10::Device device = model::ModelDevice(net);
  const at::Tensor x1 = As4d(image1, 0).to(device), x2 = As4d(image2, 1).to(device);
  PairStageSeconds local;
  PairStageSeconds& t = seconds ? *seconds : local;
  auto start = Clock::now();
  model::Encoded e1, e2;
  if (SameShape(x1, x2)) {
    const model::Encoded both = net->encode(torch::cat({x1, x2}));
    e1 = both.Slice(0, 1);
    e2 = both.Slice(1, 2);
  } else {
    e1 = net->encode(x1);
    e2 = net->encode(x2);
  }
  model::SynchronizeDevice(device);
  t.encoder = SecondsSince(start);
  start = Clock::now();
  const model::Decoded d = net->decode(e1, e2);
  model::SynchronizeDevice(device);
  t.decoder = SecondsSince(start);
  start = Clock::now();
  model::PairOutput out;
  out.view1 = net->head(1, d.view1, e1.height, e1.width);
  out.view2 = net->head(2, d.view2, e2.height, e2.width);
  model::SynchronizeDevice(device);
  t.heads = SecondsSince(start);
  CheckFiniteOutput(out.view1.pts3d, out.view1.conf, "view 1");
  CheckFiniteOutput(out.view2.pts3d, out.view2.conf, "view 2");
  return out;
}

std::vector<model::Encoded> EncodeImages(model::Dust3r& net, const std::vector<at::Tensor>& images,
                                         const InferenceOptions& options, InferenceStats* stats) {
  CheckInputs(images, {}, options);
  if (options.tune_malloc) TuneMallocForTensorLoops();
  torch::NoGradGuard no_grad;
  const c10::Device device = model::ModelDevice(net);
  InferenceStats local;
  InferenceStats& st = stats ? *stats : local;
  const int n = static_cast<int>(images.size());

  // Which images actually need encoding (a duplicated image shares its storage), grouped by size
  // so that each group runs as one batch (bounded by 2 x batch_size images).
  auto start = Clock::now();
  std::vector<int> source(n);
  std::map<std::pair<int64_t, int64_t>, std::vector<int>> groups;
  for (int i = 0; i < n; ++i) {
    source[i] = i;
    for (int k = 0; k < i; ++k) {
      if (images[k].is_same(images[i]) ||
          (images[k].data_ptr() == images[i].data_ptr() && images[k].sizes() == images[i].sizes() &&
           images[k].strides() == images[i].strides())) {
        source[i] = source[k];
        break;
      }
    }
    if (source[i] == i) groups[{images[i].size(-2), images[i].size(-1)}].push_back(i);
  }
  std::vector<model::Encoded> cache(n);
  const size_t chunk = static_cast<size_t>(2 * options.batch_size);
  for (const auto& [shape, members] : groups) {
    for (size_t s = 0; s < members.size(); s += chunk) {
      std::vector<at::Tensor> batch;
      std::vector<int> ids(members.begin() + s,
                           members.begin() + std::min(members.size(), s + chunk));
      for (int i : ids) batch.push_back(As4d(images[i], i).to(device));
      model::Encoded e = net->encode(batch.size() == 1 ? batch[0] : torch::cat(batch));
      for (size_t k = 0; k < ids.size(); ++k) {
        const int64_t kk = static_cast<int64_t>(k);
        cache[ids[k]] = e.Slice(kk, kk + 1);
      }
      st.images_encoded += static_cast<int>(ids.size());
      ++st.encoder_batches;
    }
  }
  for (int i = 0; i < n; ++i) cache[i] = cache[source[i]];
  model::SynchronizeDevice(device);
  st.encoder_seconds += SecondsSince(start);
  return cache;
}

align::PairPredictions DecodePairs(model::Dust3r& net, const std::vector<model::Encoded>& encoded,
                                   const std::vector<align::Edge>& edges,
                                   const InferenceOptions& options, InferenceStats* stats,
                                   const InferenceProgress& progress) {
  CheckPairs(edges, static_cast<int>(encoded.size()), options);
  torch::NoGradGuard no_grad;
  const c10::Device device = model::ModelDevice(net);
  InferenceStats local;
  InferenceStats& st = stats ? *stats : local;
  bool same_size = true;
  for (const model::Encoded& e : encoded)
    same_size = same_size && e.height == encoded[0].height && e.width == encoded[0].width;

  // Decoder and heads per batch of pairs.
  auto start = Clock::now();
  align::PairPredictions out;
  out.edges = edges;
  const int total = static_cast<int>(edges.size());
  const int batch = same_size ? options.batch_size : 1;
  for (int s = 0; s < total; s += batch) {
    std::vector<model::Encoded> parts1, parts2;
    for (int e = s; e < std::min(total, s + batch); ++e) {
      parts1.push_back(encoded[edges[e].first]);
      parts2.push_back(encoded[edges[e].second]);
    }
    const model::Encoded e1 = model::Encoded::Cat(parts1), e2 = model::Encoded::Cat(parts2);
    const model::Decoded d = net->decode(e1, e2);
    const model::HeadOutput h1 = net->head(1, d.view1, e1.height, e1.width);
    const model::HeadOutput h2 = net->head(2, d.view2, e2.height, e2.width);
    if (!h1.conf.defined() || !h2.conf.defined())
      Fail("inference: the model has no confidence output (conf_mode), which alignment needs");
    AppendBatch(h1, h2, options.storage, &out);
    st.pairs_decoded += static_cast<int>(parts1.size());
    ++st.decoder_batches;
    if (progress) progress(std::min(total, s + batch), total);
  }
  model::SynchronizeDevice(device);
  st.decoder_seconds += SecondsSince(start);
  return out;
}

align::PairPredictions InferPairs(model::Dust3r& net, const std::vector<at::Tensor>& images,
                                  const std::vector<align::Edge>& edges,
                                  const InferenceOptions& options, InferenceStats* stats,
                                  const InferenceProgress& progress) {
  CheckInputs(images, edges, options);
  InferenceStats local;
  InferenceStats& st = stats ? *stats : local;
  const std::vector<model::Encoded> encoded = EncodeImages(net, images, options, &st);
  return DecodePairs(net, encoded, edges, options, &st, progress);
}

align::ImageSimilarity ImageSimilarities(const std::vector<model::Encoded>& encoded) {
  namespace F = torch::nn::functional;
  const auto unit_rows = F::NormalizeFuncOptions().dim(1);
  torch::NoGradGuard no_grad;
  std::vector<at::Tensor> rows;
  for (const model::Encoded& e : encoded) {
    // Mean of the token directions: each token counts alike, whatever its norm.
    const at::Tensor tokens = e.tokens.to(torch::kFloat32).reshape({-1, e.tokens.size(-1)});
    rows.push_back(
        F::normalize(F::normalize(tokens, unit_rows).mean(0, /*keepdim=*/true), unit_rows));
  }
  const at::Tensor d = torch::cat(rows).cpu();
  const at::Tensor sim = torch::mm(d, d.t()).contiguous();
  return {static_cast<int>(encoded.size()),
          std::vector<float>(sim.data_ptr<float>(), sim.data_ptr<float>() + sim.numel())};
}

align::PairPredictions InferPairsNaive(model::Dust3r& net, const std::vector<at::Tensor>& images,
                                       const std::vector<align::Edge>& edges,
                                       const InferenceOptions& options, InferenceStats* stats) {
  CheckInputs(images, edges, options);
  if (options.tune_malloc) TuneMallocForTensorLoops();
  torch::NoGradGuard no_grad;
  const c10::Device device = model::ModelDevice(net);
  InferenceStats local;
  InferenceStats& st = stats ? *stats : local;
  const auto start = Clock::now();
  align::PairPredictions out;
  out.edges = edges;
  const int total = static_cast<int>(edges.size());
  const int batch = AllSameShape(images) ? options.batch_size : 1;
  for (int s = 0; s < total; s += batch) {
    std::vector<at::Tensor> x1, x2;
    for (int e = s; e < std::min(total, s + batch); ++e) {
      x1.push_back(As4d(images[edges[e].first], edges[e].first).to(device));
      x2.push_back(As4d(images[edges[e].second], edges[e].second).to(device));
    }
    const model::PairOutput o = net->forward(torch::cat(x1), torch::cat(x2));
    AppendBatch(o.view1, o.view2, options.storage, &out);
    st.images_encoded += static_cast<int>(2 * x1.size());
    st.encoder_batches += SameShape(x1[0], x2[0]) ? 1 : 2;
    st.pairs_decoded += static_cast<int>(x1.size());
    ++st.decoder_batches;
  }
  model::SynchronizeDevice(device);
  st.decoder_seconds += SecondsSince(start);
  return out;
}

}  // namespace test3r::recon
