#pragma once

// Binary little-endian PLY point clouds: x, y, z (float32), optional red/green/blue (uint8),
// optional confidence (float32) and normals. No LibTorch: plain arrays.

#include <cstdint>
#include <string>
#include <vector>

namespace test3r::io {

struct PointCloud {
  std::vector<float> xyz;         // 3 per point
  std::vector<uint8_t> rgb;       // 3 per point, or empty
  std::vector<float> confidence;  // 1 per point, or empty
  std::vector<float> normals;     // 3 per point, or empty
  size_t size() const { return xyz.size() / 3; }
};

std::string PlyBytes(const PointCloud& cloud);
void WritePly(const std::string& path, const PointCloud& cloud);  // atomic

}  // namespace test3r::io
