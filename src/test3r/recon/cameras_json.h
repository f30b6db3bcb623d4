#pragma once

// The cameras.json format (docs/pairs_format.md) parsed into plain numbers, without LibTorch, so
// that the parser can be fuzzed on its own (fuzz/cameras_json_fuzz.cc); known_cameras.h turns the
// result into tensors.

#include <array>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace test3r::recon {

struct CameraEntry {
  std::array<std::array<double, 4>, 4> cam_to_world{};
  double focal = 0;  // network pixels; fx == fy
  std::array<double, 2> principal_point{};
  std::string path;               // "" when not given
  std::array<int, 2> size{0, 0};  // network (height, width); 0, 0 when not given
};

// Validates the "images" list: a 4x4 cam_to_world and a 3x3 K of numbers per entry, one positive
// focal (fx == fy), optional path and non-negative integer height / width. Errors name `path` (the
// file) and the entry.
std::vector<CameraEntry> ParseCamerasJson(const nlohmann::json& json, const std::string& path);

}  // namespace test3r::recon
