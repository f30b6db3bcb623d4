#include "test3r/recon/known_cameras.h"

#include <torch/torch.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "test3r/io/json.h"
#include "test3r/util/error.h"

namespace test3r::recon {

KnownCameras ReadCamerasJson(const std::string& path) {
  const nlohmann::json j = io::ReadJsonFile(path);
  if (!j.is_object() || !j.contains("images") || !j["images"].is_array() || j["images"].empty())
    Fail(path, ": expected an object with a non-empty \"images\" list (cameras.json format)");
  const auto& list = j["images"];
  const int64_t n = static_cast<int64_t>(list.size());
  KnownCameras k;
  k.source = path;
  k.cams_to_world = torch::zeros({n, 4, 4}, torch::kFloat32);
  k.focals = torch::zeros({n}, torch::kFloat32);
  k.principal_points = torch::zeros({n, 2}, torch::kFloat32);
  for (int64_t i = 0; i < n; ++i) {
    const auto& e = list[i];
    try {
      const auto m = e.at("cam_to_world").get<std::vector<std::vector<double>>>();
      if (m.size() != 4) throw std::runtime_error("rows");
      for (int r = 0; r < 4; ++r) {
        if (m[r].size() != 4) throw std::runtime_error("cols");
        for (int c = 0; c < 4; ++c) k.cams_to_world[i][r][c] = m[r][c];
      }
      const auto K = e.at("K").get<std::vector<std::vector<double>>>();
      if (K.size() != 3 || K[0].size() != 3 || K[1].size() != 3) throw std::runtime_error("K");
      if (std::abs(K[0][0] - K[1][1]) > 1e-6 * std::abs(K[0][0]))
        Fail(path, ": images[", i, "].K has fx ", K[0][0], " != fy ", K[1][1],
             " (DUSt3R uses one focal)");
      k.focals[i] = K[0][0];
      k.principal_points[i][0] = K[0][2];
      k.principal_points[i][1] = K[1][2];
      k.paths.push_back(e.value("path", std::string()));
      k.sizes.push_back({e.value("height", 0), e.value("width", 0)});
    } catch (const Error&) {
      throw;
    } catch (const std::exception&) {
      Fail(path, ": images[", i, "] needs cam_to_world (4x4) and K (3x3) number arrays");
    }
    if (!(k.focals[i].item<double>() > 0))
      Fail(path, ": images[", i, "].K has a non-positive focal");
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
