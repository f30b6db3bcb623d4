#include "test3r/io/ply.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "test3r/util/error.h"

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

// Big-endian bytes of a float / double / int32, for hand-built binary_big_endian files.
std::string Be(const void* p, size_t n) {
  std::string s(static_cast<const char*>(p), n);
  return std::string(s.rbegin(), s.rend());
}
std::string BeF(float v) { return Be(&v, 4); }
std::string BeD(double v) { return Be(&v, 8); }
std::string BeI(int32_t v) { return Be(&v, 4); }

TEST(PlyRead, RoundTripsTheWriter) {
  PointCloud c;
  c.xyz = {1, 2, 3, -4, 5.5f, 6};
  c.normals = {0, 0, 1, 1, 0, 0};
  c.rgb = {10, 20, 30, 40, 50, 60};
  c.confidence = {1.5f, 2.5f};
  const PointCloud r = ParsePly(PlyBytes(c), "mem");
  EXPECT_EQ(r.xyz, c.xyz);
  EXPECT_EQ(r.normals, c.normals);
  EXPECT_EQ(r.rgb, c.rgb);
  EXPECT_EQ(r.confidence, c.confidence);
}

TEST(PlyRead, AsciiWithFacesAndExtraProperties) {
  const std::string text =
      "ply\r\nformat ascii 1.0\r\ncomment made by hand\r\nelement vertex 2\r\n"
      "property double x\r\nproperty double y\r\nproperty double z\r\nproperty float alpha\r\n"
      "property float red\r\nproperty float green\r\nproperty float blue\r\n"
      "element face 1\r\nproperty list uchar int vertex_indices\r\nend_header\r\n"
      "0.5 -1 2e1 7 1 0.5 0\r\n3 4 5 8 0 0 2\r\n3 0 1 1\r\n";
  const PointCloud r = ParsePly(text, "mem");
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r.xyz, (std::vector<float>{0.5f, -1, 20, 3, 4, 5}));
  EXPECT_EQ(r.rgb, (std::vector<uint8_t>{255, 128, 0, 0, 0, 255}));  // float colours scaled
  EXPECT_TRUE(r.normals.empty());
  EXPECT_TRUE(r.confidence.empty());
}

TEST(PlyRead, BigEndianMixedTypesAfterAnotherElement) {
  std::string b =
      "ply\nformat binary_big_endian 1.0\nelement camera 1\nproperty int id\n"
      "property list uchar float params\nelement vertex 2\nproperty float x\nproperty double y\n"
      "property int z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
      "property float nx\nproperty float ny\nproperty float nz\nproperty float confidence\n"
      "end_header\n";
  b += BeI(7) + std::string(1, '\x02') + BeF(1) + BeF(2);  // the camera record, skipped
  for (int i = 0; i < 2; ++i) {
    b += BeF(1.25f + i) + BeD(-2.5 - i) + BeI(-3 - i) + "\x01\x02\xff";
    b += BeF(0) + BeF(1) + BeF(0) + BeF(0.75f);
  }
  const PointCloud r = ParsePly(b, "mem");
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r.xyz, (std::vector<float>{1.25f, -2.5f, -3, 2.25f, -3.5f, -4}));
  EXPECT_EQ(r.rgb, (std::vector<uint8_t>{1, 2, 255, 1, 2, 255}));
  EXPECT_EQ(r.normals, (std::vector<float>{0, 1, 0, 0, 1, 0}));
  EXPECT_EQ(r.confidence, (std::vector<float>{0.75f, 0.75f}));
}

void ExpectPlyError(const std::string& bytes, const std::string& fragment) {
  try {
    ParsePly(bytes, "bad.ply");
    ADD_FAILURE() << "no error; expected '" << fragment << "'";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("bad.ply"), std::string::npos) << what;
    EXPECT_NE(what.find(fragment), std::string::npos) << what << " (expected " << fragment << ")";
    EXPECT_EQ(what.find('\n'), std::string::npos) << what;
  }
}

const char kHead[] = "ply\nformat binary_little_endian 1.0\nelement vertex ";
const char kXyz[] = "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";

TEST(PlyRead, RejectsMalformedInput) {
  ExpectPlyError("", "no 'ply' magic");
  ExpectPlyError("plyx\n", "no 'ply' magic");
  ExpectPlyError("ply\nformat ascii 1.0\n", "no end_header");
  ExpectPlyError("ply\nend_header\n", "no format line");
  ExpectPlyError("ply\nformat foo 1.0\nend_header\n", "unknown PLY format");
  ExpectPlyError("ply\nformat ascii 2.0\nend_header\n", "unsupported PLY version");
  ExpectPlyError("ply\nformat ascii 1.0\nproperty float x\nend_header\n", "before any element");
  ExpectPlyError("ply\nformat ascii 1.0\nelement vertex -1\nend_header\n", "bad PLY element");
  ExpectPlyError("ply\nformat ascii 1.0\nelement vertex 99999999999999999999\nend_header\n",
                 "bad PLY element");
  ExpectPlyError("ply\nformat ascii 1.0\nelement vertex 1\nproperty half x\nend_header\n",
                 "bad PLY property");
  ExpectPlyError("ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int i\nend_header\n",
                 "bad PLY property");
  ExpectPlyError("ply\nformat ascii 1.0\nfoo\nend_header\n", "unknown PLY header keyword");
  ExpectPlyError("ply\nformat ascii 1.0\nelement face 0\nend_header\n", "no vertex element");
  ExpectPlyError("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
                 "no x, y, z");
  ExpectPlyError(std::string(kHead) + "2" + kXyz + std::string(20, '\0'), "declares 2 vertices");
  ExpectPlyError(std::string(kHead) + "1000000000000" + kXyz, "declares 1000000000000 vertices");
  ExpectPlyError(
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n1 2 zz\n",
      "bad PLY number");
  ExpectPlyError(
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n1 2 3 4 5          \n",
      "truncated");
  ExpectPlyError(
      "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int i\n"
      "element vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
      "end_header\n-3 1 2 3\n",
      "bad PLY list length");
  ExpectPlyError(
      "ply\nformat binary_little_endian 1.0\nelement face 3\nproperty int a\n"
      "element vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
      "end_header\n12345678",
      "truncated");
}

TEST(PlyRead, NonFiniteValuesAreSafe) {
  const std::string text =
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\n"
      "property double z\nproperty double red\nproperty double green\nproperty double blue\n"
      "end_header\nnan 1e300 -1e300 nan 1e300 -5\ninf 0 0 0.5 -inf 2\n";
  const PointCloud r = ParsePly(text, "mem");
  EXPECT_TRUE(std::isnan(r.xyz[0]));
  EXPECT_TRUE(std::isinf(r.xyz[1]) && r.xyz[1] > 0);
  EXPECT_TRUE(std::isinf(r.xyz[2]) && r.xyz[2] < 0);
  EXPECT_EQ(r.rgb, (std::vector<uint8_t>{0, 255, 0, 128, 0, 255}));
}

// Random corruptions of valid files must either parse or fail with an Error: never crash, hang or
// trip the sanitizers.
TEST(PlyRead, SurvivesRandomCorruption) {
  PointCloud c;
  for (int i = 0; i < 20; ++i) {
    c.xyz.insert(c.xyz.end(), {float(i), float(-i), 0.5f * i});
    c.rgb.insert(c.rgb.end(), {uint8_t(i), 2, 3});
    c.confidence.push_back(float(i));
  }
  const std::string binary = PlyBytes(c);
  const std::string ascii =
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "1 2 3\n4 5 6\n3 0 1 1\n";
  std::mt19937 rng(5);
  for (const std::string& base : {binary, ascii}) {
    for (int trial = 0; trial < 3000; ++trial) {
      std::string bytes = base;
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int e = 0; e < edits; ++e) {
        const size_t at = rng() % bytes.size();
        switch (rng() % 3) {
          case 0:
            bytes[at] = static_cast<char>(rng());
            break;
          case 1:
            bytes.resize(at);
            break;
          default:
            bytes.insert(at, 1, "0123456789 \n-e."[rng() % 15]);
        }
        if (bytes.empty()) break;
      }
      try {
        const PointCloud r = ParsePly(bytes, "fuzz");
        EXPECT_EQ(r.xyz.size() % 3, 0u);
      } catch (const Error&) {
      }
    }
  }
}

}  // namespace
}  // namespace test3r::io
