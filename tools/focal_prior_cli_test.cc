// --focal-prior exif through the CLI: JPEGs whose EXIF data this test writes (libexif), the
// priors fixed or as initial values in reconstruct and align, the images without EXIF estimated
// with a note, and the refusals (one line, non-zero exit, no output folder).

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "cli_testing.h"
#include "test3r/image/exif.h"
#include "test3r/image/exif_testing.h"
#include "test3r/io/json.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace {

using namespace test3r::cli::testing;  // NOLINT
using test3r::image::testing::ExifTags;

class FocalPriorCli : public ::testing::Test {
 protected:
  void SetUp() override {
    TEST3R_REQUIRE_CLI();
    dir_ = test3r::testing::MakeTempDir("t3focal");
    cv::Mat big(200, 300, CV_8UC3);
    cv::theRNG().state = 11;
    cv::randu(big, cv::Scalar::all(0), cv::Scalar::all(255));
    cv::GaussianBlur(big, big, cv::Size(0, 0), 4);
    const std::optional<uint16_t> f35[] = {28, 35, std::nullopt};
    for (int i = 0; i < 3; ++i) {
      ExifTags tags;
      tags.focal35 = f35[i];
      if (!f35[i]) tags.plane_x = {{1000, 1}};  // EXIF data, but no focal in it
      test3r::image::testing::WriteJpegWithExif(Image(i), big(cv::Rect(20 * i, 10, 160, 120)),
                                                tags);
    }
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  std::string Image(int i) const { return dir_ + "/v" + std::to_string(i) + ".jpg"; }
  std::string Images() const { return Image(0) + " " + Image(1) + " " + Image(2); }
  std::string Base() const {
    return "reconstruct --dtype fp32 --random-init " + SmallConfig() +
           " --size 224 --threads 1 --niter 5 ";
  }
  // What the CLI must use: the EXIF focal at the loader's network size (224 crop of 160 x 120).
  double Expected(int i) const {
    const auto im = test3r::image::LoadImage(Image(i), {224, 16, false});
    return test3r::image::ExifFocalInNetworkPixels(im).value();
  }
  std::vector<double> Focals(const std::string& out) const {
    const nlohmann::json j = test3r::io::ReadJsonFile(out + "/cameras.json");
    std::vector<double> f;
    for (const auto& e : j["images"]) f.push_back(e["focal"].get<double>());
    return f;
  }
  std::string dir_;
};

TEST_F(FocalPriorCli, FixedPriorsAreTheExifFocalsAndTheOthersAreEstimated) {
  const std::string out = dir_ + "/fixed";
  const CliResult r = RunCli(Base() + Images() + " --focal-prior exif --focal-fixed --out " + out +
                             " --save-pairs " + dir_ + "/pairs.safetensors");
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.out.find("focal prior: " + Image(0) + ": "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(" network pixels from EXIF (fixed)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("focal prior: " + Image(2) +
                       ": no FocalLength or FocalLengthIn35mmFilm in its EXIF data; its focal is "
                       "estimated"),
            std::string::npos)
      << r.out;
  std::vector<double> f = Focals(out);
  ASSERT_EQ(f.size(), 3u);
  const double e0 = Expected(0), e1 = Expected(1);
  EXPECT_NEAR(f[0] / e0, 1.0, 1e-5) << f[0] << " vs " << e0;
  EXPECT_NEAR(f[1] / e1, 1.0, 1e-5) << f[1] << " vs " << e1;
  EXPECT_NEAR(e1 / e0, 35.0 / 28.0, 1e-9);
  // transforms.json carries them (per frame, since they differ).
  const nlohmann::json t = test3r::io::ReadJsonFile(out + "/transforms.json");
  EXPECT_NEAR(t["frames"][1]["fl_x"].get<double>(), f[1], 1e-6);

  // align from the saved pairs reads the same files' EXIF data.
  const std::string aligned = dir_ + "/aligned";
  const CliResult a = RunCli("align --pairs " + dir_ +
                             "/pairs.safetensors --niter 5 --threads 1 --focal-prior exif "
                             "--focal-fixed --out " +
                             aligned);
  ASSERT_EQ(a.rc, 0) << a.err;
  EXPECT_NE(a.out.find("focal prior: " + Image(1)), std::string::npos) << a.out;
  f = Focals(aligned);
  EXPECT_NEAR(f[0] / e0, 1.0, 1e-5);
  EXPECT_NEAR(f[1] / e1, 1.0, 1e-5);

  // Not fixed: the priors start the optimisation, which moves them.
  const CliResult moved = RunCli(Base() + Images() + " --focal-prior exif --out " + dir_ + "/free");
  ASSERT_EQ(moved.rc, 0) << moved.err;
  EXPECT_EQ(moved.out.find("(fixed)"), std::string::npos) << moved.out;
  EXPECT_NE(moved.out.find(" network pixels from EXIF"), std::string::npos) << moved.out;
}

TEST_F(FocalPriorCli, BadPriorsAreOneLineErrorsAndWriteNothing) {
  ExifTags tags;
  tags.focal35 = 3;
  const std::string bad = dir_ + "/bad.jpg";
  test3r::image::testing::WriteJpegWithExif(bad, cv::Mat(120, 160, CV_8UC3, cv::Scalar(9, 9, 9)),
                                            tags);
  const std::string out = dir_ + "/out";
  ExpectOneLineError(RunCli(Base() + Image(0) + " " + bad + " --focal-prior exif --out " + out),
                     bad + ": EXIF FocalLengthIn35mmFilm 3 mm is not a usable focal length");
  ExpectOneLineError(RunCli(Base() + Images() + " --focal-fixed --out " + out), "--focal-fixed");
  ExpectOneLineError(RunCli(Base() + Images() + " --focal-prior lens --out " + out),
                     "--focal-prior lens: expected exif or none");
  ExpectOneLineError(RunCli(Base() + Images() + " --focal-prior exif --focal 100 --out " + out),
                     "--focal-prior exif");
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
