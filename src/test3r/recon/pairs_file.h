#pragma once

// The pairwise predictions of a scene in one safetensors file (`reconstruct --save-pairs`, read by
// `align --pairs`); the tensor names are documented in docs/pairs_format.md so that other tools
// can write such files.

#include <string>
#include <vector>

#include "test3r/align/pair_predictions.h"
#include "test3r/image/image.h"

namespace test3r::recon {

struct PairsFile {
  align::PairPredictions predictions;  // float32 CPU
  // One per image, in index order: height/width always; path, rgb, original size, scale and crop
  // when the file has them (otherwise "", undefined, the network size, 1 and 0). tensor is unset.
  std::vector<image::Image> images;
};

// Writes edges, image shapes and the predictions; with `images` non-empty also their paths,
// original sizes, scale and crop, and with store_rgb their pixels. Atomic.
void SavePairs(const std::string& path, const align::PairPredictions& predictions,
               const std::vector<image::Image>& images = {}, bool store_rgb = false);

// Reads and validates such a file: every image index 0..n-1 used, shapes consistent; errors name
// the file and the tensor.
PairsFile LoadPairs(const std::string& path);

}  // namespace test3r::recon
