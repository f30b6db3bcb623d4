#include "test3r/image/image_header.h"

#include <gtest/gtest.h>

#include <string>

namespace test3r::image {
namespace {

std::string Be(uint32_t v, int n) {
  std::string s;
  for (int i = n - 1; i >= 0; --i) s += static_cast<char>((v >> (8 * i)) & 0xFF);
  return s;
}
std::string Le(uint32_t v, int n) {
  std::string s;
  for (int i = 0; i < n; ++i) s += static_cast<char>((v >> (8 * i)) & 0xFF);
  return s;
}

std::string Png(uint32_t w, uint32_t h) {
  return std::string("\x89PNG\r\n\x1a\n", 8) + Be(13, 4) + "IHDR" + Be(w, 4) + Be(h, 4) +
         std::string("\x08\x02\0\0\0", 5) + Be(0, 4);
}

std::string Jpeg(uint32_t w, uint32_t h, uint8_t frame = 0xC0) {
  const std::string app0 = std::string("\xFF\xE0", 2) + Be(16, 2) + "JFIF" + std::string(10, '\0');
  const std::string exif = std::string("\xFF\xE1", 2) + Be(100, 2) + std::string(98, 'x');
  const std::string dht = std::string("\xFF\xC4", 2) + Be(4, 2) + std::string(2, '\0');
  const std::string sof = std::string("\xFF", 1) + static_cast<char>(frame) + Be(11, 2) + "\x08" +
                          Be(h, 2) + Be(w, 2) + "\x01" + std::string(3, '\0');
  return std::string("\xFF\xD8", 2) + app0 + exif + "\xFF\xFF" + dht + sof + "\xFF\xDA";
}

std::string Bmp(int32_t w, int32_t h) {
  return "BM" + Le(0, 4) + Le(0, 4) + Le(54, 4) + Le(40, 4) + Le(static_cast<uint32_t>(w), 4) +
         Le(static_cast<uint32_t>(h), 4) + Le(1, 2) + Le(24, 2) + std::string(24, '\0');
}

std::string Tiff(uint32_t w, uint32_t h, bool big_endian) {
  auto n = [&](uint32_t v, int bytes) { return big_endian ? Be(v, bytes) : Le(v, bytes); };
  // Header, then an IFD of three entries: compression (ignored), width as SHORT, height as LONG.
  std::string s = big_endian ? std::string("MM\0*", 4) : std::string("II*\0", 4);
  s += n(8, 4) + n(3, 2);
  s += n(259, 2) + n(3, 2) + n(1, 4) + n(1, 2) + n(0, 2);
  s += n(256, 2) + n(3, 2) + n(1, 4) + n(w, 2) + n(0, 2);
  s += n(257, 2) + n(4, 2) + n(1, 4) + n(h, 4);
  return s + n(0, 4);
}

std::string Webp(const std::string& chunk, const std::string& payload) {
  return "RIFF" + Le(0, 4) + "WEBP" + chunk + Le(static_cast<uint32_t>(payload.size()), 4) +
         payload;
}

void ExpectDims(const std::string& file, int64_t w, int64_t h) {
  SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h));
  const auto dims = ReadImageDims(file);
  ASSERT_TRUE(dims.has_value());
  EXPECT_EQ(dims->width, w);
  EXPECT_EQ(dims->height, h);
}

TEST(ImageHeader, ReadsEveryFormatsDeclaredSize) {
  ExpectDims(Png(640, 480), 640, 480);
  ExpectDims(Png(100000, 100000), 100000, 100000);
  ExpectDims(Jpeg(4032, 3024), 4032, 3024);
  ExpectDims(Jpeg(17, 9, 0xC2), 17, 9);  // progressive
  ExpectDims(Bmp(33, 21), 33, 21);
  ExpectDims(Bmp(33, -21), 33, 21);  // top-down
  ExpectDims(Tiff(300, 200, false), 300, 200);
  ExpectDims(Tiff(300, 70000, true), 300, 70000);
  ExpectDims(Webp("VP8X", std::string(4, '\0') + Le(1999, 3) + Le(999, 3)), 2000, 1000);
  ExpectDims(Webp("VP8L", "\x2f" + Le((99u << 14) | 199u, 4)), 200, 100);
  ExpectDims(Webp("VP8 ", std::string(3, '\0') + "\x9d\x01\x2a" + Le(320, 2) + Le(240, 2)), 320,
             240);
}

TEST(ImageHeader, UnknownOrCutShortIsNoAnswer) {
  EXPECT_FALSE(ReadImageDims("").has_value());
  EXPECT_FALSE(ReadImageDims("GIF89a....").has_value());
  // A scan before any frame header, and a zero segment length.
  EXPECT_FALSE(ReadImageDims(std::string("\xFF\xD8\xFF\xDA", 4)).has_value());
  EXPECT_FALSE(ReadImageDims(std::string("\xFF\xD8\xFF\xE0\0\0", 6)).has_value());
  for (const std::string& file : {Png(64, 48), Jpeg(64, 48), Bmp(64, 48), Tiff(64, 48, false),
                                  Webp("VP8X", std::string(10, '\1'))}) {
    // Every prefix shorter than the size fields: no answer, and no read past the end (ASan).
    for (size_t n = 0; n + 1 < file.size(); ++n) {
      const std::string prefix = file.substr(0, n);
      const auto dims = ReadImageDims(prefix);
      if (dims) {
        EXPECT_GT(n, 20u) << n;
      }
    }
  }
}

TEST(ImageHeader, TiffEntriesOutsideTheFileAreNoAnswer) {
  std::string tiff = Tiff(64, 48, false);
  tiff[4] = '\xF0';  // the IFD offset points past the end
  EXPECT_FALSE(ReadImageDims(tiff).has_value());
}

}  // namespace
}  // namespace test3r::image
