// PLY point clouds (ascii, binary little / big endian, any scalar types, other elements skipped).

#include <cstdlib>

#include "fuzz/fuzz_main.h"
#include "test3r/io/ply.h"

void FuzzOne(const std::string& input) {
  const auto cloud = test3r::io::ParsePly(input, "fuzz");
  const size_t n = cloud.size();
  if ((!cloud.rgb.empty() && cloud.rgb.size() != 3 * n) ||
      (!cloud.confidence.empty() && cloud.confidence.size() != n) ||
      (!cloud.normals.empty() && cloud.normals.size() != 3 * n))
    std::abort();
}
