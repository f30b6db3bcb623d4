#include "test3r/recon/known_cameras.h"

#include <torch/torch.h>

#include "test3r/io/json.h"
#include "test3r/recon/cameras_json.h"
#include "test3r/util/error.h"

namespace test3r::recon {

KnownCameras ReadCamerasJson(const std::string& path) {
  const std::vector<CameraEntry> cameras = ParseCamerasJson(io::ReadJsonFile(path), path);
  const int64_t n = static_cast<int64_t>(cameras.size());
  KnownCameras k;
  k.source = path;
  k.cams_to_world = torch::zeros({n, 4, 4}, torch::kFloat32);
  k.focals = torch::zeros({n}, torch::kFloat32);
  k.principal_points = torch::zeros({n, 2}, torch::kFloat32);
  for (int64_t i = 0; i < n; ++i) {
    const CameraEntry& camera = cameras[i];
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) k.cams_to_world[i][r][c] = camera.cam_to_world[r][c];
    k.focals[i] = camera.focal;
    k.principal_points[i][0] = camera.principal_point[0];
    k.principal_points[i][1] = camera.principal_point[1];
    k.paths.push_back(camera.path);
    k.sizes.push_back(camera.size);
  }
  return k;
}

void ApplyKnownCameras(const KnownCameras& cameras, const std::vector<image::Image>& images,
                       align::GlobalAlignOptions* options) {
  const std::string& source = cameras.source;
  const int64_t n = cameras.cams_to_world.size(0);
  if (n != static_cast<int64_t>(images.size()))
    Fail(source, ": ", n, " cameras for ", images.size(), " images");
  for (int64_t i = 0; i < n; ++i) {
    const auto& hw = cameras.sizes[i];
    if ((hw[0] || hw[1]) && (hw[0] != images[i].height || hw[1] != images[i].width))
      Fail(source, ": images[", i, "] is ", hw[1], "x", hw[0], " but image ", images[i].path,
           " is ", images[i].width, "x", images[i].height, " at the network input size");
  }
  options->known_poses = cameras.cams_to_world;
  options->known_focals = cameras.focals;
  options->known_pp = cameras.principal_points;
  options->init = "known_poses";
}

}  // namespace test3r::recon
