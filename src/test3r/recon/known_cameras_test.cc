#include "test3r/recon/known_cameras.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace test3r::recon {
namespace {

// Three cameras in the cameras.json layout that exporter::ExportScene writes.
nlohmann::json CamerasJson() {
  nlohmann::json list = nlohmann::json::array();
  for (int i = 0; i < 3; ++i) {
    list.push_back(
        {{"path", "/photos/view" + std::to_string(i) + ".jpg"},
         {"width", 64},
         {"height", 48},
         {"cam_to_world", {{1, 0, 0, 0.1 * i}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}}},
         {"K", {{50.0 + i, 0, 32}, {0, 50.0 + i, 24}, {0, 0, 1}}}});
  }
  return {{"images", list}};
}

std::vector<image::Image> Views(int n) {
  std::vector<image::Image> images(n);
  for (auto& im : images) {
    im.width = 64;
    im.height = 48;
  }
  return images;
}

TEST(KnownCameras, ReadAndApplied) {
  const std::string dir = test3r::testing::MakeTempDir("t3cams");
  WriteFileAtomic(dir + "/cameras.json", CamerasJson().dump());
  const KnownCameras k = ReadCamerasJson(dir + "/cameras.json");
  EXPECT_EQ(k.source, dir + "/cameras.json");
  EXPECT_NEAR(k.cams_to_world[2][0][3].item<double>(), 0.2, 1e-6);
  EXPECT_NEAR(k.focals[2].item<double>(), 52, 1e-6);
  EXPECT_EQ(k.paths[1], "/photos/view1.jpg");
  align::GlobalAlignOptions opt;
  ApplyKnownCameras(k, Views(3), &opt);
  EXPECT_EQ(opt.init, "known_poses");
  EXPECT_TRUE(opt.known_pp.defined());
  EXPECT_THROW(ApplyKnownCameras(k, Views(2), &opt), Error);
  std::vector<image::Image> other = Views(3);
  other[0].width = 32;
  EXPECT_THROW(ApplyKnownCameras(k, other, &opt), Error);
  WriteFileAtomic(dir + "/bad.json", "{\"images\": [{\"K\": 1}]}");
  try {
    ReadCamerasJson(dir + "/bad.json");
    FAIL() << "no error";
  } catch (const Error& err) {
    EXPECT_NE(std::string(err.what()).find("bad.json"), std::string::npos);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace test3r::recon
