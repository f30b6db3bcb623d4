#pragma once

// The evaluation datasets in their published on-disk formats (none is downloaded here):
//
//   7scenes    as preprocessed for SimpleRecon / Spann3R / CUT3R (Test3R eval/mv_recon/data.py
//              SevenScenes): ROOT/<scene>/TestSplit.txt ("sequence2" lines) and
//              ROOT/<scene>/seq-XX/frame-NNNNNN.{color.png, depth.proj.png, pose.txt}; depth uint16
//              millimetres with 65535 invalid, kept in (1 mm, 10 m]; pose cam-to-world (OpenCV
//              axes); intrinsics fx = fy = 525, (cx, cy) = (320, 240); one keyframe every 200.
//   nrgbd      Neural RGB-D (NRGBD): ROOT/<scene>/images/img<i>.png, depth/depth<i>.png (uint16
//              mm, kept in (1 mm, 10 m]), poses.txt (4 lines per frame, OpenGL cam-to-world;
//              'nan' frames get the identity as upstream); f = 554.2562584220408, (320, 240); one
//              keyframe every min(500, frames / 2).
//   synthetic  what `test3r synth` writes: the 7scenes layout plus frame-NNNNNN.intrinsics.txt,
//              every frame a keyframe.
//   dtu, eth3d as RobustMVD (rmvd) lays them out, with its sample lists ("robustmvd" split: the
//              key view and its 10 source views per sample, in rmvd's order) read from rmvd's
//              pickles dtu.robustmvd.mvd.pickle / eth3d.robustmvd.mvd.pickle: DTU
//              ROOT/scanN/images/NNNNNNNN.png and gt_depths/NNNNNNNN.pfm (millimetres); ETH3D
//              ROOT/<scene>/images/dslr_images/DSC_NNNN.JPG and
//              ground_truth_depth/dslr_images/DSC_NNNN.JPG (raw float32, metres, the image's size).
//
// 3D-reconstruction views are cropped and resized as Test3R's evaluation does
// (BaseStereoViewDataset._crop_resize_if_necessary: crop centred on the principal point, Lanczos /
// bicubic to 512x384, depth by nearest neighbour; 224: that, then a centred 224x224 crop), so the
// network sees exactly those pixels and the ground truth is pixel-aligned with its output.
// Multi-view-depth views are the original files, preprocessed like upstream load_images; the key
// view's ground truth stays at its original resolution (RobustMVD compares there).

#include <array>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "test3r/eval/metrics.h"
#include "test3r/image/image.h"

namespace test3r::eval {

enum class DatasetKind { kSevenScenes, kNrgbd, kSynthetic, kDtu, kEth3d };
DatasetKind ParseDatasetKind(const std::string& name);  // 7scenes nrgbd synthetic dtu eth3d
std::string DatasetName(DatasetKind kind);
// DTU and ETH3D are multi-view depth benchmarks (Table 2); the others 3D reconstruction (Table 1).
bool IsDepthBenchmark(DatasetKind kind);

struct DatasetOptions {
  std::string root;
  // Network input, from the model (model::ModelConfig::Input): 224 -> 224x224; any other size S
  // -> S x (3S/4 rounded down to a multiple of patch_size), the transpose for portrait views.
  // Depth benchmarks pass it to upstream's load_images (long side S).
  int size = 0;
  int patch_size = 0;
  int keyframe_every = 0;           // 0: the dataset's stride (200, 500, 1)
  int max_views = 0;                // 0: all; else the first N keyframes / key + N-1 sources
  std::vector<std::string> scenes;  // empty: all; else full names or their first component
  std::string split = "test";       // 7scenes / synthetic: TestSplit.txt or TrainSplit.txt
  std::string sample_list;  // dtu / eth3d: rmvd pickle; "" = ROOT/<dataset>.robustmvd.mvd.pickle
};

using Intrinsics = std::array<double, 9>;  // 3x3 row-major

// One scene (or depth sample) ready for reconstruction and scoring.
struct EvalScene {
  std::string name;                  // e.g. "chess/seq-03", "scan1/key000000"
  std::vector<image::Image> images;  // the reconstruction's input, in order
  std::vector<std::string> sources;  // the file each image came from
  // 3D reconstruction: per image, at its network resolution.
  std::vector<cv::Mat> depths;         // CV_32FC1 metres, 0 = invalid
  std::vector<Intrinsics> intrinsics;  // pixel (u, v) = (column, row)
  std::vector<Pose> poses;             // cam-to-world, OpenCV axes
  // Multi-view depth: the key view and its ground truth at its own resolution (normally the
  // original image's).
  int key_view = -1;
  cv::Mat key_depth;  // CV_32FC1 metres, 0 = invalid
};

class Dataset {
 public:
  // Lists the scenes (Error when the root does not have the dataset's layout or a requested
  // scene is missing).
  static std::unique_ptr<Dataset> Open(DatasetKind kind, const DatasetOptions& options);
  virtual ~Dataset() = default;

  DatasetKind kind() const { return kind_; }
  const DatasetOptions& options() const { return options_; }
  const std::vector<std::string>& scenes() const { return scenes_; }
  // Reads scene `index` of scenes(); errors name the file.
  virtual EvalScene Load(size_t index) const = 0;

 protected:
  Dataset(DatasetKind kind, DatasetOptions options);
  // Keeps the scenes options.scenes asks for (all when empty); Error for a name matching none.
  void SetScenes(std::vector<std::string> all);

 private:
  DatasetKind kind_;
  DatasetOptions options_;
  std::vector<std::string> scenes_;
};

// The pieces of the loaders, for tests and for other tools.

// Test3R's crop-resize of an RGB (CV_8UC3) + depth (CV_32FC1, same size) + K view to the network
// resolution of `size` and `patch_size` (see DatasetOptions::size); all three are updated. Square
// views are made landscape (upstream picks at random). Error when the principal point is within a
// fifth of the image of its border (upstream's assertion).
void CropResizeView(int size, int patch_size, cv::Mat* rgb, cv::Mat* depth, Intrinsics* k);

// A grey ("Pf") PFM image as CV_32FC1, rows top to bottom (the file stores them bottom-up).
cv::Mat ReadPfm(const std::string& path);
std::string PfmBytes(const cv::Mat& image);  // little-endian "Pf", the inverse of ReadPfm

// Per-pixel points (3 floats per pixel, row-major) of a depth map seen by K at cam_to_world
// (depthmap_to_absolute_camera_coordinates), and whether each pixel is valid (depth > 0).
void DepthToWorld(const cv::Mat& depth, const Intrinsics& k, const Pose& cam_to_world,
                  std::vector<float>* points, std::vector<uint8_t>* valid);

}  // namespace test3r::eval
