#include "test3r/io/ply.h"

#include <cstring>
#include <sstream>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace test3r::io {

std::string PlyBytes(const PointCloud& c) {
  const size_t n = c.size();
  const bool has_rgb = c.rgb.size() == 3 * n && n > 0;
  const bool has_conf = c.confidence.size() == n && n > 0;
  const bool has_normals = c.normals.size() == 3 * n && n > 0;
  std::ostringstream h;
  h << "ply\nformat binary_little_endian 1.0\ncomment written by test3r\nelement vertex " << n
    << "\n"
    << "property float x\nproperty float y\nproperty float z\n";
  if (has_normals) h << "property float nx\nproperty float ny\nproperty float nz\n";
  if (has_rgb) h << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (has_conf) h << "property float confidence\n";
  h << "end_header\n";
  std::string out = h.str();
  const size_t stride = 12 + (has_normals ? 12 : 0) + (has_rgb ? 3 : 0) + (has_conf ? 4 : 0);
  const size_t start = out.size();
  out.resize(start + stride * n);
  char* p = out.data() + start;
  for (size_t i = 0; i < n; ++i) {
    std::memcpy(p, &c.xyz[3 * i], 12);
    p += 12;
    if (has_normals) {
      std::memcpy(p, &c.normals[3 * i], 12);
      p += 12;
    }
    if (has_rgb) {
      std::memcpy(p, &c.rgb[3 * i], 3);
      p += 3;
    }
    if (has_conf) {
      std::memcpy(p, &c.confidence[i], 4);
      p += 4;
    }
  }
  return out;
}

void WritePly(const std::string& path, const PointCloud& cloud) {
  WriteFileAtomic(path, PlyBytes(cloud));
}

}  // namespace test3r::io
