#include "test3r/recon/cameras_json.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>

#include "test3r/util/error.h"

namespace test3r::recon {

namespace {

// An optional non-negative integer key (nlohmann's value<int> casts 1e30 without checking: UB).
int OptionalSize(const nlohmann::json& entry, const char* key, const std::string& path, size_t i) {
  if (!entry.contains(key)) return 0;
  const auto& v = entry[key];
  const int64_t max = std::numeric_limits<int>::max();
  if (v.is_number_unsigned() && v.get<uint64_t>() <= static_cast<uint64_t>(max))
    return static_cast<int>(v.get<uint64_t>());
  if (!v.is_number_unsigned() && v.is_number_integer() && v.get<int64_t>() >= 0 &&
      v.get<int64_t>() <= max)
    return static_cast<int>(v.get<int64_t>());
  Fail(path, ": images[", i, "].", key, " must be a non-negative integer, got ", v.dump());
}

}  // namespace

std::vector<CameraEntry> ParseCamerasJson(const nlohmann::json& j, const std::string& path) {
  if (!j.is_object() || !j.contains("images") || !j["images"].is_array() || j["images"].empty())
    Fail(path, ": expected an object with a non-empty \"images\" list (cameras.json format)");
  const auto& list = j["images"];
  std::vector<CameraEntry> cameras;
  for (size_t i = 0; i < list.size(); ++i) {
    const auto& e = list[i];
    CameraEntry camera;
    std::vector<std::vector<double>> K;
    try {
      const auto m = e.at("cam_to_world").get<std::vector<std::vector<double>>>();
      if (m.size() != 4) throw std::runtime_error("rows");
      for (int r = 0; r < 4; ++r) {
        if (m[r].size() != 4) throw std::runtime_error("cols");
        for (int c = 0; c < 4; ++c) camera.cam_to_world[r][c] = m[r][c];
      }
      K = e.at("K").get<std::vector<std::vector<double>>>();
      if (K.size() != 3 || K[0].size() != 3 || K[1].size() != 3) throw std::runtime_error("K");
      camera.path = e.value("path", std::string());
    } catch (const std::exception&) {
      Fail(path, ": images[", i, "] needs cam_to_world (4x4) and K (3x3) number arrays");
    }
    if (std::abs(K[0][0] - K[1][1]) > 1e-6 * std::abs(K[0][0]))
      Fail(path, ": images[", i, "].K has fx ", K[0][0], " != fy ", K[1][1],
           " (DUSt3R uses one focal)");
    camera.focal = K[0][0];
    camera.principal_point = {K[0][2], K[1][2]};
    camera.size = {OptionalSize(e, "height", path, i), OptionalSize(e, "width", path, i)};
    if (!(camera.focal > 0)) Fail(path, ": images[", i, "].K has a non-positive focal");
    cameras.push_back(std::move(camera));
  }
  return cameras;
}

}  // namespace test3r::recon
