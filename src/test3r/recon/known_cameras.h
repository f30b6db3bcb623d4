#pragma once

// Cameras known before the reconstruction (a cameras.json that test3r wrote, or any file in that
// format), applied to the global alignment as upstream's preset_pose / preset_focal /
// preset_principal_point.

#include <ATen/core/Tensor.h>

#include <array>
#include <string>
#include <vector>

#include "test3r/align/global_aligner.h"
#include "test3r/image/image.h"

namespace test3r::recon {

struct KnownCameras {
  at::Tensor cams_to_world;     // [n, 4, 4] float32
  at::Tensor focals;            // [n] network pixels
  at::Tensor principal_points;  // [n, 2] network pixels
  std::vector<std::string> paths;
  std::vector<std::array<int, 2>> sizes;  // network (height, width); 0, 0 when not given
  std::string source;                     // the file, for messages
};

// Poses and intrinsics of a cameras.json (docs/pairs_format.md); errors name the file and entry.
KnownCameras ReadCamerasJson(const std::string& path);

// Sets known poses, focals and principal points (init "known_poses") after checking that the
// cameras match the images in count and network size.
void ApplyKnownCameras(const KnownCameras& cameras, const std::vector<image::Image>& images,
                       align::GlobalAlignOptions* options);

}  // namespace test3r::recon
