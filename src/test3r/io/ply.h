#pragma once

// PLY point clouds. The writer emits binary little-endian x, y, z (float32), optional normals
// nx, ny, nz (float32), red/green/blue (uint8) and confidence (float32). The reader takes what
// other tools write: ascii, binary_little_endian and binary_big_endian, any scalar property type,
// other elements (faces, ...) and properties skipped. No LibTorch: plain arrays.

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

// Parses the "vertex" element: x, y, z are required; nx/ny/nz, red/green/blue and confidence are
// read when all of a group is present (float colours in [0, 1] are scaled to 0..255). `source`
// names the data in errors. Any malformed, truncated or oversized input is a one-line Error.
PointCloud ParsePly(const std::string& bytes, const std::string& source);
PointCloud ReadPly(const std::string& path);

}  // namespace test3r::io
