#include "test3r/image/image.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "test3r/image/resample.h"
#include "test3r/io/safetensors.h"
#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r::image {
namespace {

// ---------------------------------------------------------------------------------------------
// Helpers

cv::Mat RandomRgb(int width, int height, int seed) {
  cv::Mat rgb(height, width, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(rgb, cv::RNG::UNIFORM, 0, 256);
  return rgb;
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

std::string ErrorMessage(const std::function<void()>& body) {
  try {
    body();
  } catch (const Error& e) {
    return e.what();
  }
  return "<no Error thrown>";
}

// Agreement of our [1,3,H,W] tensor with upstream's, in [-1, 1] units.
struct Parity {
  double max_abs = 0;
  double exact = 0;   // fraction of identical values
  double within = 0;  // fraction within 2/255 in [0, 1] units, i.e. 4/255 in [-1, 1] units
};

Parity Compare(const at::Tensor& ours, const at::Tensor& reference) {
  const at::Tensor diff = (ours - reference).abs();
  Parity p;
  p.max_abs = diff.max().item<double>();
  p.exact = diff.eq(0).to(torch::kDouble).mean().item<double>();
  p.within = diff.le(4.0 / 255 + 1e-6).to(torch::kDouble).mean().item<double>();
  return p;
}

struct FixtureCase {
  std::string key;
  std::string sample;  // folder and file-name prefix under shared/samples
};

const std::vector<FixtureCase>& FixtureCases() {
  static const std::vector<FixtureCase> cases = {
      {"chateau1", "chateau/Chateau1.png"},
      {"tower_portrait", "nle_tower/01D90321-69C8-439F-B0B0-E87E7634741C"},
      {"tower_landscape", "nle_tower/2679C386-1DC0-4443-81B5-93D7EDE4AB37"},
  };
  return cases;
}

std::string FindSample(const std::string& prefix) {
  const fs::path wanted = fs::path(testing::SharedDir()) / "samples" / prefix;
  for (const auto& entry : fs::directory_iterator(wanted.parent_path())) {
    if (entry.path().filename().string().rfind(wanted.filename().string(), 0) == 0) {
      return entry.path().string();
    }
  }
  return "";
}

// Checks shape and true_shape against the fixture and returns the parity numbers.
Parity CheckAgainstFixture(const Image& image, const io::TensorFile& fixture,
                           const std::string& name) {
  const at::Tensor& reference = fixture.at(name + ".img");
  const at::Tensor& true_shape = fixture.at(name + ".true_shape");
  EXPECT_EQ(image.tensor.sizes(), reference.sizes()) << name;
  EXPECT_EQ(image.height, true_shape[0][0].item<int>()) << name;
  EXPECT_EQ(image.width, true_shape[0][1].item<int>()) << name;
  if (image.tensor.sizes() != reference.sizes()) return {};
  return Compare(image.tensor, reference);
}

// ---------------------------------------------------------------------------------------------
// Upstream parity (fixtures)

TEST(ImageParity, ResamplerOnUpstreamDecodedPixelsIsExact) {
  TEST3R_REQUIRE_FIXTURES();
  const std::string dir = testing::FixturesDir() + "/preprocess";
  const io::TensorFile fixture = io::LoadSafetensors(dir + "/preprocess.safetensors");
  for (const FixtureCase& c : FixtureCases()) {
    const cv::Mat rgb = ReadRgb(dir + "/" + c.key + "_decoded_rgb.png");
    for (int size : {512, 224}) {
      const std::string name = c.key + "_" + std::to_string(size);
      const Parity p = CheckAgainstFixture(PreprocessRgb(rgb, {size, 16}), fixture, name);
      std::printf(
          "[parity] %-20s decoded pixels: max|d| = %.6f ([-1,1] units), exact %.6f, "
          "within 2/255 %.6f\n",
          name.c_str(), p.max_abs, p.exact, p.within);
      // Same pixels in, same integer arithmetic: identical float32 values expected.
      EXPECT_EQ(p.max_abs, 0.0) << name;
    }
  }
}

TEST(ImageParity, FullPathFromFilesWithinTolerance) {
  TEST3R_REQUIRE_FIXTURES();
  const io::TensorFile fixture =
      io::LoadSafetensors(testing::FixturesDir() + "/preprocess/preprocess.safetensors");
  for (const FixtureCase& c : FixtureCases()) {
    const std::string path = FindSample(c.sample);
    ASSERT_FALSE(path.empty()) << "sample not found: " << c.sample;
    // Decoder agreement alone (OpenCV's vs PIL's), for information: JPEG decoders may differ.
    const cv::Mat ours = ReadRgb(path);
    const cv::Mat pil =
        ReadRgb(testing::FixturesDir() + "/preprocess/" + c.key + "_decoded_rgb.png");
    ASSERT_EQ(ours.size(), pil.size()) << path;
    std::printf("[decode] %-20s max level difference to PIL's decoding: %.0f\n", c.key.c_str(),
                cv::norm(ours, pil, cv::NORM_INF));
    for (int size : {512, 224}) {
      const std::string name = c.key + "_" + std::to_string(size);
      const Image image = LoadImage(path, {size, 16});
      EXPECT_EQ(image.path, path);
      const Parity p = CheckAgainstFixture(image, fixture, name);
      std::printf(
          "[parity] %-20s from file:      max|d| = %.6f ([-1,1] units), exact %.6f, "
          "within 2/255 %.6f\n",
          name.c_str(), p.max_abs, p.exact, p.within);
      // JPEG decoders may differ by a level or so; the resize itself is exact.
      EXPECT_GE(p.within, 0.999) << name;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Geometry of PreprocessRgb

TEST(Preprocess, Size512Shapes) {
  // Portrait 1000x1334 -> 384x512 (as upstream's tower_portrait), landscape mirrored.
  Image portrait = PreprocessRgb(RandomRgb(1000, 1334, 1), {512, 16});
  EXPECT_EQ(portrait.width, 384);
  EXPECT_EQ(portrait.height, 512);
  EXPECT_EQ(portrait.original_width, 1000);
  EXPECT_EQ(portrait.original_height, 1334);
  EXPECT_EQ(portrait.tensor.sizes(), (std::vector<int64_t>{1, 3, 512, 384}));
  EXPECT_EQ(portrait.tensor.scalar_type(), torch::kFloat32);
  EXPECT_EQ(portrait.rgb.sizes(), (std::vector<int64_t>{512, 384, 3}));
  EXPECT_EQ(portrait.rgb.scalar_type(), torch::kUInt8);
  // Resized to 384x512 (round(1000 * 512 / 1334) = 384): nothing cropped.
  EXPECT_DOUBLE_EQ(portrait.scale_x, 384.0 / 1000);
  EXPECT_DOUBLE_EQ(portrait.scale_y, 512.0 / 1334);
  EXPECT_EQ(portrait.crop_x, 0);
  EXPECT_EQ(portrait.crop_y, 0);

  // Square images become 4:3 unless square_ok.
  Image square = PreprocessRgb(RandomRgb(224, 224, 2), {512, 16});
  EXPECT_EQ(square.width, 512);
  EXPECT_EQ(square.height, 384);
  EXPECT_EQ(square.crop_y, 64);
  Image square_ok = PreprocessRgb(RandomRgb(224, 224, 2), {512, 16, /*square_ok=*/true});
  EXPECT_EQ(square_ok.width, 512);
  EXPECT_EQ(square_ok.height, 512);

  // Centre crop to multiples of 16: 700x300 -> resized 512x219 -> cropped 512x208.
  Image cropped = PreprocessRgb(RandomRgb(700, 300, 3), {512, 16});
  EXPECT_EQ(cropped.width, 512);
  EXPECT_EQ(cropped.height, 208);
  EXPECT_EQ(cropped.crop_y, 109 - 104);
}

TEST(Preprocess, Size224ShortSideAndSquareCrop) {
  Image image = PreprocessRgb(RandomRgb(1334, 1000, 4), {224, 16});
  EXPECT_EQ(image.width, 224);
  EXPECT_EQ(image.height, 224);
  // Long side round(224 * 1.334) = 299: resized 299x224, crop x from 149 - 112 = 37.
  EXPECT_DOUBLE_EQ(image.scale_x, 299.0 / 1334);
  EXPECT_DOUBLE_EQ(image.scale_y, 224.0 / 1000);
  EXPECT_EQ(image.crop_x, 37);
  EXPECT_EQ(image.crop_y, 0);
}

TEST(Preprocess, SizesRoundHalfToEvenLikePython) {
  // 1021 * 512 / 1024 = 510.5 exactly: Python's round gives 510, not 511.
  EXPECT_DOUBLE_EQ(PreprocessRgb(RandomRgb(1024, 1021, 5), {512, 16}).scale_y, 510.0 / 1021);
  // 5 * 512 / 1024 = 2.5 -> 2.
  EXPECT_DOUBLE_EQ(PreprocessRgb(RandomRgb(1024, 5, 6), {512, 1}).scale_y, 2.0 / 5);
}

TEST(Preprocess, UnchangedSizeIsACopy) {
  // Long side already 224 at size 224: Pillow's resize returns a copy, so do we.
  const cv::Mat rgb = RandomRgb(224, 224, 7);
  const Image image = PreprocessRgb(rgb, {224, 16});
  const at::Tensor original = torch::from_blob(rgb.data, {224, 224, 3}, torch::kUInt8);
  EXPECT_TRUE(torch::equal(image.rgb, original));
}

TEST(Preprocess, NormalisationMatchesToTensorNormalize) {
  const cv::Mat rgb = RandomRgb(300, 200, 8);
  const Image image = PreprocessRgb(rgb, {224, 16});
  const at::Tensor expected =
      ((image.rgb.permute({2, 0, 1}).to(torch::kFloat32) / 255 - 0.5) / 0.5).unsqueeze(0);
  EXPECT_TRUE(torch::equal(image.tensor, expected));
  EXPECT_GE(image.tensor.min().item<float>(), -1.0f);
  EXPECT_LE(image.tensor.max().item<float>(), 1.0f);
}

TEST(Preprocess, RejectsBadArguments) {
  const cv::Mat rgb = RandomRgb(32, 32, 9);
  EXPECT_NE(ErrorMessage([&] {
              PreprocessRgb(rgb, {0, 16});
            }).find("invalid size 0"),
            std::string::npos);
  EXPECT_NE(ErrorMessage([&] {
              PreprocessRgb(rgb, {512, -1});
            }).find("patch size -1"),
            std::string::npos);
  EXPECT_NE(ErrorMessage([&] {
              PreprocessRgb(cv::Mat(), {512, 16});
            }).find("CV_8UC3"),
            std::string::npos);
  // Too elongated: 4000x4 -> 512x1, the crop to multiples of 16 rows is empty.
  EXPECT_NE(ErrorMessage([&] {
              PreprocessRgb(RandomRgb(4000, 4, 10), {512, 16});
            }).find("empty"),
            std::string::npos);
  // A thin strip in the square-crop mode is refused before the huge intermediate is allocated.
  const std::string strip = ErrorMessage([&] {
    PreprocessRgb(RandomRgb(1, 60000, 11), {224, 16});
  });
  EXPECT_NE(strip.find("(1x60000): its aspect ratio needs a 224x13440000 intermediate"),
            std::string::npos)
      << strip;
  EXPECT_NO_THROW(PreprocessRgb(RandomRgb(20, 300, 12), {224, 16}));
}

// An image that fits inside one patch is refused in both modes (a 1x1 PNG gave a scene of 0
// points); one side of at least a patch is read as upstream reads it.
TEST(Preprocess, RefusesAnImageSmallerThanOnePatch) {
  for (const int size : {224, 512}) {
    for (const auto& [w, h] : {std::pair{1, 1}, std::pair{15, 15}, std::pair{8, 12}}) {
      const std::string message = ErrorMessage([&] {
        PreprocessRgb(RandomRgb(w, h, 13), {size, 16});
      });
      EXPECT_NE(message.find("RGB image (" + std::to_string(w) + "x" + std::to_string(h) +
                             "): smaller than one 16x16 patch"),
                std::string::npos)
          << message;
    }
    EXPECT_NO_THROW(PreprocessRgb(RandomRgb(16, 16, 14), {size, 16}));
    EXPECT_NO_THROW(PreprocessRgb(RandomRgb(16, 12, 15), {size, 16}));
  }
  EXPECT_NO_THROW(PreprocessRgb(RandomRgb(1, 1, 16), {512, 1}));  // a patch of one pixel
}

// ---------------------------------------------------------------------------------------------
// ResizePil

TEST(ResizePil, SameSizeIsACopy) {
  const cv::Mat rgb = RandomRgb(40, 30, 11);
  const cv::Mat out = ResizePil(rgb, 40, 30, ResampleFilter::kLanczos);
  EXPECT_NE(out.data, rgb.data);
  EXPECT_EQ(cv::norm(out, rgb, cv::NORM_INF), 0);
}

TEST(ResizePil, ConstantImagesStayConstant) {
  for (ResampleFilter filter : {ResampleFilter::kBicubic, ResampleFilter::kLanczos}) {
    for (cv::Size size : {cv::Size(13, 7), cv::Size(97, 130), cv::Size(40, 301)}) {
      const cv::Mat flat(60, 80, CV_8UC3, cv::Scalar(0, 128, 255));
      const cv::Mat out = ResizePil(flat, size.width, size.height, filter);
      ASSERT_EQ(out.size(), size);
      EXPECT_EQ(cv::norm(out, cv::Mat(size, CV_8UC3, cv::Scalar(0, 128, 255)), cv::NORM_INF), 0);
    }
  }
}

TEST(ResizePil, OneDimensionChangesOnly) {
  // Only the horizontal pass runs: every output column depends on its own row only.
  cv::Mat rows(20, 50, CV_8UC1);
  for (int y = 0; y < rows.rows; ++y) rows.row(y).setTo(y * 10);
  const cv::Mat out = ResizePil(rows, 17, 20, ResampleFilter::kLanczos);
  for (int y = 0; y < out.rows; ++y) {
    EXPECT_EQ(cv::norm(out.row(y), cv::Mat(1, 17, CV_8UC1, cv::Scalar(y * 10)), cv::NORM_INF), 0);
  }
  // Only the vertical pass runs: every output row depends on its own column only.
  const cv::Mat columns = rows.t();
  const cv::Mat out2 = ResizePil(columns, 20, 17, ResampleFilter::kBicubic);
  ASSERT_EQ(out2.size(), cv::Size(20, 17));
  for (int x = 0; x < out2.cols; ++x) {
    EXPECT_EQ(cv::norm(out2.col(x), cv::Mat(17, 1, CV_8UC1, cv::Scalar(x * 10)), cv::NORM_INF), 0);
  }
}

TEST(ResizePil, DownscaleAveragesAndUpscaleInterpolates) {
  // A 2:1 Lanczos downscale of alternating columns (0, 200) is close to their mean.
  cv::Mat stripes(8, 64, CV_8UC1);
  for (int x = 0; x < stripes.cols; ++x) stripes.col(x).setTo(x % 2 ? 200 : 0);
  const cv::Mat down = ResizePil(stripes, 32, 8, ResampleFilter::kLanczos);
  double lo, hi;
  cv::minMaxLoc(down.colRange(4, 28), &lo, &hi);
  EXPECT_GE(lo, 95);
  EXPECT_LE(hi, 105);
  // Bicubic upscale of a ramp is monotonic.
  cv::Mat ramp(1, 10, CV_8UC1);
  for (int x = 0; x < ramp.cols; ++x) ramp.at<uint8_t>(0, x) = static_cast<uint8_t>(x * 25);
  const cv::Mat up = ResizePil(ramp, 37, 1, ResampleFilter::kBicubic);
  for (int x = 1; x < up.cols; ++x) EXPECT_GE(up.at<uint8_t>(0, x), up.at<uint8_t>(0, x - 1));
}

TEST(ResizePil, RejectsBadInput) {
  EXPECT_THROW(ResizePil(cv::Mat(), 4, 4, ResampleFilter::kBicubic), Error);
  EXPECT_THROW(ResizePil(cv::Mat(4, 4, CV_32FC3), 2, 2, ResampleFilter::kBicubic), Error);
  EXPECT_THROW(ResizePil(RandomRgb(4, 4, 12), 0, 2, ResampleFilter::kBicubic), Error);
}

// ---------------------------------------------------------------------------------------------
// Decoding: EXIF orientation, colour conversion, errors

// An APP1 segment holding a little-endian TIFF with one IFD entry: Orientation (0x0112, SHORT).
std::string ExifOrientationSegment(uint16_t orientation) {
  std::string tiff;
  auto u16 = [&](uint16_t v) {
    tiff.push_back(static_cast<char>(v & 0xff));
    tiff.push_back(static_cast<char>(v >> 8));
  };
  auto u32 = [&](uint32_t v) {
    u16(static_cast<uint16_t>(v & 0xffff));
    u16(static_cast<uint16_t>(v >> 16));
  };
  tiff += "II";
  u16(42);
  u32(8);  // offset of IFD0
  u16(1);  // one entry
  u16(0x0112);
  u16(3);  // SHORT
  u32(1);  // one value, stored inline (padded to 4 bytes)
  u16(orientation);
  u16(0);
  u32(0);  // no next IFD
  const std::string payload = std::string("Exif\0\0", 6) + tiff;
  const size_t length = payload.size() + 2;
  std::string segment = {'\xff', '\xe1', static_cast<char>(length >> 8),
                         static_cast<char>(length & 0xff)};
  return segment + payload;
}

// 96x48 RGB quadrants: top-left red, top-right green, bottom-left blue, bottom-right white.
cv::Mat QuadrantsRgb() {
  cv::Mat rgb(48, 96, CV_8UC3);
  rgb(cv::Rect(0, 0, 48, 24)).setTo(cv::Scalar(255, 0, 0));
  rgb(cv::Rect(48, 0, 48, 24)).setTo(cv::Scalar(0, 255, 0));
  rgb(cv::Rect(0, 24, 48, 24)).setTo(cv::Scalar(0, 0, 255));
  rgb(cv::Rect(48, 24, 48, 24)).setTo(cv::Scalar(255, 255, 255));
  return rgb;
}

// The colour at the centre of each quadrant of `rgb`: TL, TR, BL, BR.
std::vector<cv::Vec3b> QuadrantColours(const cv::Mat& rgb) {
  const int w = rgb.cols, h = rgb.rows;
  return {rgb.at<cv::Vec3b>(h / 4, w / 4), rgb.at<cv::Vec3b>(h / 4, 3 * w / 4),
          rgb.at<cv::Vec3b>(3 * h / 4, w / 4), rgb.at<cv::Vec3b>(3 * h / 4, 3 * w / 4)};
}

void ExpectColour(const cv::Vec3b& got, const cv::Vec3b& want, const std::string& what) {
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], want[c], 12) << what << " channel " << c;
}

TEST(ReadRgb, AppliesExifOrientation) {
  const std::string dir = testing::MakeTempDir("test3r_image_exif");
  cv::Mat bgr;
  cv::cvtColor(QuadrantsRgb(), bgr, cv::COLOR_RGB2BGR);
  std::vector<uint8_t> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, 95}));
  const std::string plain(jpeg.begin(), jpeg.end());
  ASSERT_EQ(plain.substr(0, 2), "\xff\xd8");

  const cv::Vec3b red(255, 0, 0), green(0, 255, 0), blue(0, 0, 255), white(255, 255, 255);
  struct Case {
    uint16_t orientation;
    int width, height;
    std::vector<cv::Vec3b> quadrants;  // TL, TR, BL, BR once displayed upright
  };
  const std::vector<Case> cases = {
      {1, 96, 48, {red, green, blue, white}},
      {3, 96, 48, {white, blue, green, red}},  // rotated 180 degrees
      {6, 48, 96, {blue, red, white, green}},  // rotated 90 degrees clockwise
      {8, 48, 96, {green, white, red, blue}},  // rotated 90 degrees counter-clockwise
  };
  for (const Case& c : cases) {
    const std::string path = dir + "/orientation" + std::to_string(c.orientation) + ".jpg";
    WriteBytes(path, plain.substr(0, 2) + ExifOrientationSegment(c.orientation) + plain.substr(2));
    const cv::Mat rgb = ReadRgb(path);
    ASSERT_EQ(rgb.cols, c.width) << path;
    ASSERT_EQ(rgb.rows, c.height) << path;
    const std::vector<cv::Vec3b> got = QuadrantColours(rgb);
    for (int q = 0; q < 4; ++q) ExpectColour(got[q], c.quadrants[q], path);

    const Image image = LoadImage(path, {224, 16});
    EXPECT_EQ(image.original_width, c.width) << path;
    EXPECT_EQ(image.original_height, c.height) << path;
  }
  fs::remove_all(dir);
}

TEST(ReadRgb, GrayscaleIsReplicated) {
  const std::string dir = testing::MakeTempDir("test3r_image_gray");
  cv::Mat gray(20, 30, CV_8UC1);
  for (int y = 0; y < gray.rows; ++y) {
    for (int x = 0; x < gray.cols; ++x) gray.at<uint8_t>(y, x) = static_cast<uint8_t>(x * 8 + y);
  }
  const std::string path = dir + "/gray.png";
  ASSERT_TRUE(cv::imwrite(path, gray));
  const cv::Mat rgb = ReadRgb(path);
  ASSERT_EQ(rgb.type(), CV_8UC3);
  std::vector<cv::Mat> channels;
  cv::split(rgb, channels);
  for (const cv::Mat& channel : channels) EXPECT_EQ(cv::norm(channel, gray, cv::NORM_INF), 0);
  fs::remove_all(dir);
}

TEST(ReadRgb, AlphaIsDroppedNotComposited) {
  const std::string dir = testing::MakeTempDir("test3r_image_rgba");
  cv::Mat bgra(20, 30, CV_8UC4);
  cv::RNG(13).fill(bgra, cv::RNG::UNIFORM, 0, 256);
  bgra.col(0).setTo(cv::Scalar(10, 20, 30, 0));  // fully transparent but coloured
  const std::string path = dir + "/rgba.png";
  ASSERT_TRUE(cv::imwrite(path, bgra));
  cv::Mat expected;
  cv::cvtColor(bgra, expected, cv::COLOR_BGRA2RGB);
  const cv::Mat rgb = ReadRgb(path);
  ASSERT_EQ(rgb.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(rgb, expected, cv::NORM_INF), 0);
  fs::remove_all(dir);
}

TEST(ReadRgb, SixteenBitKeepsTheHighByte) {
  // PIL's convert('RGB') of a 16-bit PNG and OpenCV's IMREAD_COLOR both keep value >> 8.
  const std::string dir = testing::MakeTempDir("test3r_image_16bit");
  const cv::Mat rgb8 = RandomRgb(30, 20, 15);
  cv::Mat bgr8, bgr16;
  cv::cvtColor(rgb8, bgr8, cv::COLOR_RGB2BGR);
  bgr8.convertTo(bgr16, CV_16UC3, 257);  // v * 257: high byte v, low byte v
  const std::string path = dir + "/deep.png";
  ASSERT_TRUE(cv::imwrite(path, bgr16));
  const cv::Mat read = ReadRgb(path);
  ASSERT_EQ(read.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(read, rgb8, cv::NORM_INF), 0);
  fs::remove_all(dir);
}

TEST(ReadRgb, RefusesAHugeHeaderBeforeDecoding) {
  // 57 bytes that declare a 100000 x 100000 PNG: 30 GB if decoded.
  const std::string dir = testing::MakeTempDir("test3r_image_huge");
  std::string png("\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR\0\x01\x86\xa0\0\x01\x86\xa0\x08\x02\0\0\0", 29);
  png += std::string(28, '\0');
  const std::string path = dir + "/huge.png";
  WriteBytes(path, png);
  const std::string message = ErrorMessage([&] { LoadImage(path, {512, 16}); });
  EXPECT_NE(message.find(path), std::string::npos) << message;
  EXPECT_NE(message.find("100000x100000"), std::string::npos) << message;
  EXPECT_EQ(message.find('\n'), std::string::npos) << message;
  fs::remove_all(dir);
}

TEST(ReadRgb, ErrorsNameTheFile) {
  const std::string dir = testing::MakeTempDir("test3r_image_errors");
  const std::string missing = dir + "/missing_view.jpg";
  std::string message = ErrorMessage([&] { LoadImage(missing, {512, 16}); });
  EXPECT_NE(message.find(missing), std::string::npos) << message;
  EXPECT_EQ(message.find('\n'), std::string::npos) << message;

  const std::string garbage = dir + "/garbage_view.jpg";
  WriteBytes(garbage, "this is not a JPEG file");
  message = ErrorMessage([&] { LoadImage(garbage, {512, 16}); });
  EXPECT_NE(message.find(garbage), std::string::npos) << message;
  EXPECT_EQ(message.find('\n'), std::string::npos) << message;

  message = ErrorMessage([&] { ReadRgb(dir); });
  EXPECT_NE(message.find("is a directory"), std::string::npos) << message;

  const std::string tiny = dir + "/tiny.png";
  ASSERT_TRUE(cv::imwrite(tiny, RandomRgb(4000, 4, 14)));
  message = ErrorMessage([&] { LoadImage(tiny, {512, 16}); });
  EXPECT_NE(message.find(tiny), std::string::npos) << message;
  fs::remove_all(dir);
}

// ---------------------------------------------------------------------------------------------
// ListImages

TEST(ListImages, FiltersBySupportedExtensionAndSortsByName) {
  const std::string dir = testing::MakeTempDir("test3r_image_list");
  for (const char* name : {"b.JPG", "a.png", "c.txt", "d.Jpeg", "e.webp", "f.TIFF", "g.bmp"}) {
    WriteBytes(dir + "/" + name, "x");
  }
  fs::create_directory(dir + "/folder.png");
  const std::vector<std::string> expected = {dir + "/a.png",  dir + "/b.JPG",  dir + "/d.Jpeg",
                                             dir + "/e.webp", dir + "/f.TIFF", dir + "/g.bmp"};
  EXPECT_EQ(ListImages(dir), expected);
  fs::remove_all(dir);
}

TEST(ListImages, ErrorsOnMissingOrEmptyFolder) {
  const std::string dir = testing::MakeTempDir("test3r_image_list_empty");
  WriteBytes(dir + "/notes.txt", "x");
  std::string message = ErrorMessage([&] { ListImages(dir); });
  EXPECT_NE(message.find(dir), std::string::npos) << message;
  message = ErrorMessage([&] { ListImages(dir + "/nope"); });
  EXPECT_NE(message.find(dir + "/nope"), std::string::npos) << message;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace test3r::image
