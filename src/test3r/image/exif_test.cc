// EXIF focal lengths read with libexif from JPEGs this test writes (libexif builds the APP1
// segment), their conversion to network pixels, and the refusals.

#include "test3r/image/exif.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "test3r/image/exif_testing.h"
#include "test3r/util/error.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r::image {
namespace {

using testing::ExifTags;
using testing::WriteJpegWithExif;

class Exif : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test3r::testing::MakeTempDir("t3exif"); }
  void TearDown() override { fs::remove_all(dir_); }
  // A 64 x 48 JPEG with `tags`.
  std::string Write(const std::string& name, const ExifTags& tags) {
    const std::string path = dir_ + "/" + name;
    WriteJpegWithExif(path, cv::Mat(48, 64, CV_8UC3, cv::Scalar(40, 90, 200)), tags);
    return path;
  }
  std::string dir_;
};

TEST_F(Exif, FocalLengthIn35mmFilmGoesThroughTheDiagonal) {
  ExifTags tags;
  tags.focal35 = 28;
  const auto f = ReadExifFocal(Write("a.jpg", tags), 64, 48);
  ASSERT_TRUE(f);
  EXPECT_EQ(f->source, "FocalLengthIn35mmFilm");
  EXPECT_EQ(f->mm35, 28);
  EXPECT_NEAR(f->pixels, 28 * 80 / std::hypot(36.0, 24.0), 1e-9);  // diagonal 80 px
  // A 3:2 image: the same as through the long side (36 mm).
  EXPECT_NEAR(ReadExifFocal(dir_ + "/a.jpg", 60, 40)->pixels, 28 * 60 / 36.0, 1e-9);
}

TEST_F(Exif, FocalLengthWithTheFocalPlaneResolution) {
  ExifTags tags;
  tags.focal = {{42, 10}};     // 4.2 mm
  tags.plane_x = {{1000, 1}};  // pixels per cm
  tags.plane_unit = 3;
  auto f = ReadExifFocal(Write("b.jpg", tags), 64, 48);
  ASSERT_TRUE(f);
  EXPECT_EQ(f->source, "FocalLength and FocalPlaneXResolution");
  EXPECT_NEAR(f->pixels, 420, 1e-9);
  EXPECT_NEAR(f->mm35, 420 * std::hypot(36.0, 24.0) / 80, 1e-9);
  tags.plane_unit.reset();  // inch, EXIF's default
  tags.plane_x = {{2540, 1}};
  f = ReadExifFocal(Write("c.jpg", tags), 64, 48);
  ASSERT_TRUE(f);
  EXPECT_NEAR(f->pixels, 420, 1e-9);
  // The 35 mm tag wins when both are there.
  tags.focal35 = 50;
  EXPECT_EQ(ReadExifFocal(Write("d.jpg", tags), 64, 48)->source, "FocalLengthIn35mmFilm");
}

TEST_F(Exif, NoUsableFocalFallsBackWithAReason) {
  std::string why;
  const std::string plain = dir_ + "/plain.jpg";
  ASSERT_TRUE(cv::imwrite(plain, cv::Mat(48, 64, CV_8UC3, cv::Scalar(1, 2, 3))));
  EXPECT_FALSE(ReadExifFocal(plain, 64, 48, &why));
  EXPECT_EQ(why, "no EXIF data");
  const std::string png = dir_ + "/p.png";
  ASSERT_TRUE(cv::imwrite(png, cv::Mat(48, 64, CV_8UC3, cv::Scalar(1, 2, 3))));
  EXPECT_FALSE(ReadExifFocal(png, 64, 48, &why));
  ExifTags tags;
  tags.plane_x = {{1000, 1}};  // EXIF, but no focal
  EXPECT_FALSE(ReadExifFocal(Write("e.jpg", tags), 64, 48, &why));
  EXPECT_NE(why.find("no FocalLength"), std::string::npos) << why;
  // 0 is EXIF's "unknown" (and what manual lenses write): a fallback, not an error.
  tags.focal35 = 0;
  tags.focal = {{0, 1}};
  EXPECT_FALSE(ReadExifFocal(Write("f.jpg", tags), 64, 48, &why));
  EXPECT_NE(why.find("FocalLength is 0"), std::string::npos) << why;
  tags.focal = {{42, 10}};
  tags.plane_x.reset();
  EXPECT_FALSE(ReadExifFocal(Write("g.jpg", tags), 64, 48, &why));
  EXPECT_NE(why.find("no FocalPlaneXResolution"), std::string::npos) << why;
  Image missing;
  missing.path = dir_ + "/missing.jpg";
  missing.original_width = 64;
  missing.original_height = 48;
  EXPECT_FALSE(ExifFocalInNetworkPixels(missing, &why));
  EXPECT_EQ(why, "the file is not there");
}

// Absurd values are one-line errors naming the file and the value.
TEST_F(Exif, AbsurdFocalsAreErrorsNamingTheFile) {
  auto message = [&](const ExifTags& tags) {
    const std::string path = Write("bad.jpg", tags);
    try {
      ReadExifFocal(path, 64, 48);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  ExifTags tags;
  tags.focal35 = 3;
  std::string m = message(tags);
  EXPECT_NE(m.find(dir_ + "/bad.jpg: EXIF FocalLengthIn35mmFilm 3 mm"), std::string::npos) << m;
  EXPECT_NE(m.find("expected 5 to 2000"), std::string::npos) << m;
  EXPECT_EQ(m.find('\n'), std::string::npos);
  tags.focal35 = 5000;
  EXPECT_NE(message(tags).find("FocalLengthIn35mmFilm 5000 mm"), std::string::npos);
  tags = {};
  tags.focal = {{42, 0}};
  EXPECT_NE(message(tags).find("FocalLength has a denominator of 0"), std::string::npos);
  tags.focal = {{420, 1}};  // 420 mm at 1000 px per cm on a 64 x 48 image: 22.7 m equivalent
  tags.plane_x = {{1000, 1}};
  tags.plane_unit = 3;
  m = message(tags);
  EXPECT_NE(m.find("FocalLength 420 mm with FocalPlaneXResolution 1000 per 10 mm"),
            std::string::npos)
      << m;
}

// In network pixels: the loader's resize (64 x 48 -> 32 x 24) scales the focal, the crop does not.
TEST_F(Exif, NetworkPixelsFollowTheLoadersResize) {
  ExifTags tags;
  tags.focal35 = 35;
  const std::string path = Write("n.jpg", tags);
  const Image im = LoadImage(path, {32, 16, false});  // long side 32, then 32 x 16 (crop)
  ASSERT_EQ(im.width, 32);
  EXPECT_EQ(im.height, 16);
  const double original = ReadExifFocal(path, 64, 48)->pixels;
  EXPECT_NEAR(*ExifFocalInNetworkPixels(im), original * 0.5, 1e-9);
}

// The sample photos (../shared/samples/nle_tower): what their EXIF data gives.
TEST(ExifSamples, NleTower) {
  const std::string shared = test3r::testing::SharedDir();
  const std::string dir = shared + "/samples/nle_tower";
  if (shared.empty() || !fs::is_directory(dir)) GTEST_SKIP() << "no " << dir << " (TEST3R_SHARED)";
  int files = 0;
  for (const std::string& path : ListImages(dir)) {
    const Image im = LoadImage(path, {512, 16, false});
    std::string why;
    const auto f = ExifFocalInNetworkPixels(im, &why);
    std::printf("%s: %s\n", fs::path(path).filename().c_str(),
                f ? std::to_string(*f).c_str() : why.c_str());
    ++files;
  }
  EXPECT_GT(files, 0);
}

}  // namespace
}  // namespace test3r::image
