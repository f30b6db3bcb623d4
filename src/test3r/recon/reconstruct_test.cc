// The reconstruction pipeline on tiny inputs: hooks, the lone image, alignment of synthetic
// predictions against their ground truth, known focals, the pairs file and the sky segmentation.

#include "test3r/recon/reconstruct.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "test3r/align/alignment_testing.h"
#include "test3r/align/geometry.h"
#include "test3r/align/scene_graph.h"
#include "test3r/align/synthetic_scene.h"
#include "test3r/io/safetensors.h"
#include "test3r/model/weights.h"
#include "test3r/recon/pairs_file.h"
#include "test3r/recon/sky.h"
#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r::recon {
namespace {

std::string SmallConfig() {
  const char* src = std::getenv("TEST3R_SOURCE_DIR");
  return std::string(src ? src : ".") + "/configs/small_random.json";
}

// A smooth random picture (blurred noise), 8-bit RGB.
cv::Mat Picture(int width, int height, int seed) {
  cv::Mat m(height, width, CV_8UC3);
  cv::theRNG().state = static_cast<uint64_t>(seed) + 1;
  cv::randu(m, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::GaussianBlur(m, m, cv::Size(0, 0), 3);
  return m;
}

TEST(Reconstruct, RunsThePipelineWithHooks) {
  at::set_num_threads(1);
  model::Dust3r net = model::RandomModel(model::ReadConfigFile(SmallConfig()), 3);
  std::vector<image::Image> images;
  for (int i = 0; i < 3; ++i)
    images.push_back(image::PreprocessRgb(Picture(96, 72, i), NetworkInput(net->config(), 224)));
  ReconstructOptions opt;
  opt.size = 224;
  opt.align.niter = 5;
  opt.ttt = ttt::TuneOptions();
  opt.ttt->prompt_length = 2;
  opt.ttt->triplets.max_triplets = 2;
  int tuned = 0, after = 0, steps = 0;
  ReconstructHooks hooks;
  hooks.ttt_progress = [&](int, int total, double) {
    ++tuned;
    EXPECT_EQ(total, 2);
  };
  hooks.after_inference = [&](const ReconstructResult& r) {
    ++after;
    EXPECT_EQ(r.predictions.edges.size(), 6u);
    EXPECT_EQ(r.inference.images_encoded, 3);
  };
  hooks.alignment_progress = [&](int, double) { ++steps; };
  const ReconstructResult r = Reconstruct(&net, {{}, images, {}}, opt, hooks);
  ASSERT_TRUE(r.tuning.has_value());  // Test3R ran on the three images before the inference
  EXPECT_EQ(r.tuning->num_triplets, 2);
  EXPECT_EQ(tuned, 2);
  EXPECT_EQ(after, 1);
  EXPECT_EQ(steps, 5);
  EXPECT_FALSE(r.used_pair_viewer);
  EXPECT_EQ(r.pairs, align::MakePairs(3));
  EXPECT_EQ(r.scene.poses_c2w.sizes(), (std::vector<int64_t>{3, 4, 4}));
  EXPECT_EQ(r.scene.depthmaps[0].sizes(), (std::vector<int64_t>{224, 224}));
  // (Random weights predict points behind the cameras, so the values themselves mean nothing.)
  EXPECT_EQ(r.scene.loss_curve.size(), 5u);
}

TEST(Reconstruct, LoneImageIsDuplicatedAndUsesThePairViewer) {
  at::set_num_threads(1);
  model::Dust3r net = model::RandomModel(model::ReadConfigFile(SmallConfig()), 3);
  ReconstructOptions opt;
  opt.size = 224;
  const ReconstructResult r = Reconstruct(
      &net, {{}, {image::PreprocessRgb(Picture(80, 80, 5), NetworkInput(net->config(), 224))}, {}},
      opt);
  EXPECT_EQ(r.images.size(), 2u);
  EXPECT_EQ(r.inference.images_encoded, 1);
  EXPECT_TRUE(r.used_pair_viewer);
  EXPECT_EQ(r.scene.focals.size(0), 2);
}

// Above kAutoCompleteMaxImages images the default graph is sparse and connected, its retrieval
// edges come from the encodings the inference then reuses (each image encoded once), and
// Test3R's triplets come from the graph.
TEST(Reconstruct, AutoGraphIsSparseAboveTheThresholdAndEncodesOnce) {
  at::set_num_threads(1);
  model::Dust3r net = model::RandomModel(model::ReadConfigFile(SmallConfig()), 3);
  const int n = align::kAutoCompleteMaxImages + 1;
  std::vector<image::Image> images;
  for (int i = 0; i < n; ++i)
    images.push_back(image::PreprocessRgb(Picture(64, 48, i), NetworkInput(net->config(), 224)));
  ReconstructOptions opt;
  opt.size = 224;
  opt.align.niter = 2;
  const ReconstructResult r = Reconstruct(&net, {{}, images, {}}, opt);
  EXPECT_EQ(r.scene_graph, align::kAutoSparseGraph);
  EXPECT_TRUE(align::IsConnected(n, r.pairs));
  EXPECT_LT(r.pairs.size(), static_cast<size_t>(n * (n - 1) / 2));
  EXPECT_EQ(r.inference.images_encoded, n);
  EXPECT_EQ(r.inference.pairs_decoded, static_cast<int>(r.pairs.size()));
  // The sequence window is in the graph whatever the (random) descriptors say.
  const auto adjacent = align::Neighbours(n, r.pairs);
  for (int i = 0; i + 2 < n; ++i) {
    EXPECT_TRUE(std::count(adjacent[i].begin(), adjacent[i].end(), i + 1)) << i;
    EXPECT_TRUE(std::count(adjacent[i].begin(), adjacent[i].end(), i + 2)) << i;
  }
  // The same inputs give the same graph.
  opt.align.niter = 0;
  EXPECT_EQ(Reconstruct(&net, {{}, images, {}}, opt).pairs, r.pairs);

  opt.ttt = ttt::TuneOptions();
  opt.ttt->prompt_length = 2;
  opt.ttt->triplets.max_triplets = 6;
  opt.ttt->report_consistency = false;
  const ReconstructResult tuned = Reconstruct(&net, {{}, images, {}}, opt);
  ASSERT_TRUE(tuned.tuning.has_value());
  EXPECT_EQ(tuned.tuning->num_triplets, 6);
  for (const ttt::Triplet& t : tuned.tuning->triplets) {
    EXPECT_TRUE(std::count(adjacent[t.ref].begin(), adjacent[t.ref].end(), t.src1));
    EXPECT_TRUE(std::count(adjacent[t.ref].begin(), adjacent[t.ref].end(), t.src2));
    EXPECT_NE(t.src1, t.src2);
  }
  // The retrieval pass ran before the prompts were tuned, so the inference encodes again.
  EXPECT_EQ(tuned.inference.images_encoded, 2 * n);
}

TEST(Reconstruct, LoadImagesNamesTheMissingFile) {
  try {
    LoadImages({"/no/such/picture.jpg"}, {224, 16});
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/no/such/picture.jpg"), std::string::npos);
  }
  EXPECT_THROW(LoadImages({}, {224, 16}), Error);
}

TEST(Align, SyntheticPredictionsGiveTheGroundTruthCameras) {
  at::set_num_threads(1);  // small tensors: threads only add synchronisation
  const auto edges = align::MakePairs(4);
  const align::SyntheticScene s = align::MakeSyntheticScene(4, edges, 48, 64, 1);
  ReconstructOptions opt;
  opt.align.niter = 150;
  const ReconstructResult aligned = Reconstruct(nullptr, {{}, {}, s.predictions}, opt);
  const align::Scene& scene = aligned.scene;
  EXPECT_FALSE(aligned.used_pair_viewer);
  // Independently of upstream: the cameras after a similarity alignment (as the pose tests).
  const align::testing::CameraErrors err =
      align::testing::CompareCamerasSim3(scene.poses_c2w, s.cams_to_world);
  std::vector<at::Tensor> world;
  for (int i = 0; i < 4; ++i)
    world.push_back(align::DepthmapToPts3d(s.depthmaps[i], s.focal, 32, 24, s.cams_to_world[i]));
  const double extent = align::testing::Extent(torch::stack(world));
  std::printf("synthetic GA vs GT after Sim3: centre %.2e of extent, rot %.3f deg\n",
              err.max_center / extent, err.max_rot_deg);
  EXPECT_LT(err.max_center, 0.02 * extent);
  EXPECT_LT(err.max_rot_deg, 1.0);
  EXPECT_NEAR(scene.focals.mean().item<double>() / s.focal, 1.0, 0.03);

  // A known focal is kept as given.
  opt.focal = 50;
  opt.align.niter = 10;
  const align::Scene fixed = Reconstruct(nullptr, {{}, {}, s.predictions}, opt).scene;
  EXPECT_LT((fixed.focals - 50).abs().max().item<double>(), 1e-4);
  opt.focal = -1;
  EXPECT_THROW(Reconstruct(nullptr, {{}, {}, s.predictions}, opt), Error);
}

TEST(Align, TwoImagesUseThePairViewerUnlessTheFocalIsKnown) {
  const align::SyntheticScene s = align::MakeSyntheticScene(2, align::MakePairs(2), 32, 48, 2);
  ReconstructOptions opt;
  EXPECT_TRUE(Reconstruct(nullptr, {{}, {}, s.predictions}, opt).used_pair_viewer);
  opt.focal = 40;
  opt.align.niter = 3;
  const ReconstructResult r = Reconstruct(nullptr, {{}, {}, s.predictions}, opt);
  EXPECT_FALSE(r.used_pair_viewer);
  EXPECT_EQ(r.scene.loss_curve.size(), 3u);
}

TEST(Align, MaskSkyZeroesTheSkyConfidence) {
  const align::SyntheticScene s = align::MakeSyntheticScene(3, align::MakePairs(3), 32, 48, 3);
  std::vector<image::Image> images(3);
  for (auto& im : images) {
    im.height = 32;
    im.width = 48;
    im.rgb = torch::zeros({32, 48, 3}, torch::kUInt8);
    im.rgb.narrow(0, 0, 16).select(2, 0).fill_(135);  // sky blue on top
    im.rgb.narrow(0, 0, 16).select(2, 1).fill_(206);
    im.rgb.narrow(0, 0, 16).select(2, 2).fill_(235);
    im.rgb.narrow(0, 16, 16).select(2, 1).fill_(120);  // green below
  }
  ReconstructOptions opt;
  opt.align.niter = 2;
  opt.mask_sky = true;
  opt.clean_depth = true;
  const align::Scene scene = Reconstruct(nullptr, {{}, images, s.predictions}, opt).scene;
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(scene.conf[i].narrow(0, 0, 16).max().item<double>(), 0.0);
    EXPECT_FALSE(scene.masks[i].narrow(0, 0, 16).any().item<bool>());
    EXPECT_GT(scene.conf[i].narrow(0, 16, 16).max().item<double>(), 1.0);
  }
}

TEST(Sky, SegmentsTheLargestBlueRegion) {
  at::Tensor rgb = torch::zeros({40, 60, 3}, torch::kUInt8);
  auto fill = [&](int r0, int r1, int c0, int c1, int r, int g, int b) {
    at::Tensor block = rgb.narrow(0, r0, r1 - r0).narrow(1, c0, c1 - c0);
    block.select(2, 0).fill_(r);
    block.select(2, 1).fill_(g);
    block.select(2, 2).fill_(b);
  };
  fill(0, 40, 0, 60, 60, 140, 40);      // grass
  fill(0, 15, 0, 60, 135, 206, 235);    // sky
  fill(30, 36, 10, 16, 135, 206, 235);  // a small blue patch on the ground
  fill(25, 26, 40, 41, 255, 255, 255);  // one bright pixel: removed by the opening
  const at::Tensor sky = SegmentSky(rgb);
  ASSERT_EQ(sky.sizes(), (std::vector<int64_t>{40, 60}));
  EXPECT_TRUE(sky.narrow(0, 0, 15).all().item<bool>());
  EXPECT_FALSE(sky.narrow(0, 15, 25).any().item<bool>());
  EXPECT_THROW(SegmentSky(torch::zeros({4, 4, 3}, torch::kFloat32)), Error);
}

TEST(Sky, BlueHueIsReadWithUpstreamsChannelSwap) {
  // Upstream converts RGB pixels with COLOR_BGR2HSV: a pure red pixel reads as blue (hue 120) and
  // is no sky, a pure blue one reads as red (hue 0) and is.
  at::Tensor rgb = torch::zeros({12, 24, 3}, torch::kUInt8);
  rgb.narrow(1, 0, 12).select(2, 0).fill_(200);
  rgb.narrow(1, 12, 12).select(2, 2).fill_(200);
  const at::Tensor sky = SegmentSky(rgb);
  EXPECT_FALSE(sky.narrow(1, 0, 12).any().item<bool>());
  EXPECT_TRUE(sky.narrow(1, 14, 8).narrow(0, 2, 8).all().item<bool>());
}

TEST(PairsFile, RoundTripsSameAndMixedSizes) {
  const std::string dir = test3r::testing::MakeTempDir("t3pairs");
  align::SyntheticScene s = align::MakeSyntheticScene(3, align::MakePairs(3), 16, 32, 4);
  std::vector<image::Image> images(3);
  for (int i = 0; i < 3; ++i) {
    images[i].height = 16;
    images[i].width = 32;
    images[i].original_height = 60;
    images[i].original_width = 120;
    images[i].scale_x = 32.0 / 120;
    images[i].scale_y = 0.3;
    images[i].crop_y = 2;
    images[i].path = "img" + std::to_string(i) + ".png";
    images[i].rgb = torch::randint(0, 256, {16, 32, 3}, torch::kUInt8);
  }
  SavePairs(dir + "/p.safetensors", s.predictions, images, true);
  const PairsFile f = LoadPairs(dir + "/p.safetensors");
  ASSERT_EQ(f.predictions.edges, s.predictions.edges);
  for (size_t e = 0; e < s.predictions.edges.size(); ++e) {
    EXPECT_TRUE(f.predictions.pts3d_j[e].equal(s.predictions.pts3d_j[e]));
    EXPECT_TRUE(f.predictions.conf_i[e].equal(s.predictions.conf_i[e]));
  }
  ASSERT_EQ(f.images.size(), 3u);
  EXPECT_EQ(f.images[2].path, "img2.png");
  EXPECT_EQ(f.images[1].original_width, 120);
  EXPECT_NEAR(f.images[1].scale_x, 32.0 / 120, 1e-7);
  EXPECT_EQ(f.images[1].crop_y, 2);
  EXPECT_TRUE(f.images[0].rgb.equal(images[0].rgb));
  const io::TensorFile raw = io::LoadSafetensors(dir + "/p.safetensors");
  EXPECT_EQ(raw.at("pred1.pts3d").sizes(), (std::vector<int64_t>{6, 16, 32, 3}));

  // Mixed sizes: one tensor per edge; no images.
  align::SyntheticScene other = align::MakeSyntheticScene(3, align::MakePairs(3), 32, 16, 5);
  align::PairPredictions mixed = s.predictions;
  for (size_t e = 0; e < mixed.edges.size(); ++e) {
    if (mixed.edges[e].first == 2) {
      mixed.pts3d_i[e] = other.predictions.pts3d_i[e];
      mixed.conf_i[e] = other.predictions.conf_i[e];
    }
    if (mixed.edges[e].second == 2) {
      mixed.pts3d_j[e] = other.predictions.pts3d_j[e];
      mixed.conf_j[e] = other.predictions.conf_j[e];
    }
  }
  SavePairs(dir + "/m.safetensors", mixed);
  const PairsFile m = LoadPairs(dir + "/m.safetensors");
  EXPECT_EQ(m.images[2].height, 32);
  EXPECT_EQ(m.images[0].height, 16);
  EXPECT_FALSE(m.images[0].rgb.defined());
  EXPECT_TRUE(io::LoadSafetensors(dir + "/m.safetensors").has("pred2.conf.5"));

  // Inconsistent shapes name the file.
  align::PairPredictions bad = s.predictions;
  bad.pts3d_j[0] = torch::zeros({8, 8, 3});
  bad.conf_j[0] = torch::zeros({8, 8});
  SavePairs(dir + "/bad.safetensors", bad);
  try {
    LoadPairs(dir + "/bad.safetensors");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.safetensors"), std::string::npos) << e.what();
  }
  // NaN points and non-positive confidences name the file, the edge and the first bad index.
  align::PairPredictions nan = s.predictions;
  nan.pts3d_j[1] = nan.pts3d_j[1].clone();
  nan.pts3d_j[1][2][3][1] = std::nanf("");
  SavePairs(dir + "/nan.safetensors", nan);
  try {
    LoadPairs(dir + "/nan.safetensors");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), dir + "/nan.safetensors: edge 1 view 2 pts3d: non-finite " +
                                         "value nan at index [2, 3, 1]");
  }
  align::PairPredictions negative = s.predictions;
  negative.conf_i[0] = -negative.conf_i[0];
  SavePairs(dir + "/negative.safetensors", negative);
  try {
    LoadPairs(dir + "/negative.safetensors");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("edge 0 view 1 conf: value -"), std::string::npos)
        << e.what();
  }
  io::SaveSafetensors(dir + "/empty.safetensors", {{"x", torch::zeros({1})}});
  EXPECT_THROW(LoadPairs(dir + "/empty.safetensors"), Error);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace test3r::recon
