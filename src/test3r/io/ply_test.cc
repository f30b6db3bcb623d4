#include "test3r/io/ply.h"

#include <gtest/gtest.h>

#include <cstring>

namespace test3r::io {
namespace {

TEST(Ply, BinaryLayoutHasHeaderAndPackedVertices) {
  PointCloud c;
  c.xyz = {1, 2, 3, 4, 5, 6};
  c.rgb = {10, 20, 30, 40, 50, 60};
  c.confidence = {1.5f, 2.5f};
  const std::string bytes = PlyBytes(c);
  const size_t end = bytes.find("end_header\n");
  ASSERT_NE(end, std::string::npos);
  EXPECT_NE(bytes.find("element vertex 2"), std::string::npos);
  EXPECT_NE(bytes.find("property float confidence"), std::string::npos);
  const size_t body = end + 11;
  ASSERT_EQ(bytes.size() - body, 2u * (12 + 3 + 4));
  float v[3];
  std::memcpy(v, bytes.data() + body + 19, 12);
  EXPECT_EQ(v[0], 4.0f);
  EXPECT_EQ(static_cast<uint8_t>(bytes[body + 19 + 12]), 40);
}

}  // namespace
}  // namespace test3r::io
