#include "test3r/recon/cameras_json.h"

#include <gtest/gtest.h>

#include "test3r/util/error.h"

namespace test3r::recon {
namespace {

nlohmann::json OneCamera() {
  return {{"images",
           {{{"path", "a.png"},
             {"height", 48},
             {"width", 64},
             {"K", {{50, 0, 32}, {0, 50, 24}, {0, 0, 1}}},
             {"cam_to_world", {{1, 0, 0, 0}, {0, 1, 0, 2}, {0, 0, 1, 0}, {0, 0, 0, 1}}}}}}};
}

std::string ErrorOf(const nlohmann::json& j) {
  try {
    ParseCamerasJson(j, "cams.json");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(CamerasJson, ReadsEntries) {
  const auto cameras = ParseCamerasJson(OneCamera(), "cams.json");
  ASSERT_EQ(cameras.size(), 1u);
  EXPECT_EQ(cameras[0].path, "a.png");
  EXPECT_EQ(cameras[0].size, (std::array<int, 2>{48, 64}));
  EXPECT_EQ(cameras[0].focal, 50);
  EXPECT_EQ(cameras[0].principal_point, (std::array<double, 2>{32, 24}));
  EXPECT_EQ(cameras[0].cam_to_world[1][3], 2);
}

TEST(CamerasJson, BadEntriesNameTheFileAndEntry) {
  EXPECT_NE(ErrorOf(nlohmann::json::array()).find("cams.json: expected an object"),
            std::string::npos);
  nlohmann::json j = OneCamera();
  j["images"][0]["K"][1][1] = 51;
  EXPECT_NE(ErrorOf(j).find("images[0].K has fx 50 != fy 51"), std::string::npos);
  j = OneCamera();
  j["images"][0]["cam_to_world"].erase(3);
  EXPECT_NE(ErrorOf(j).find("images[0] needs cam_to_world (4x4)"), std::string::npos);
  j = OneCamera();
  j["images"][0]["K"][0][0] = j["images"][0]["K"][1][1] = -5;
  EXPECT_NE(ErrorOf(j).find("non-positive focal"), std::string::npos);
  // value<int> of 1e30 was undefined behaviour; sizes must be non-negative integers.
  for (const nlohmann::json& bad :
       {nlohmann::json(1e30), nlohmann::json(-1), nlohmann::json("48"), nlohmann::json(48.5)}) {
    j = OneCamera();
    j["images"][0]["height"] = bad;
    EXPECT_NE(ErrorOf(j).find("images[0].height must be a non-negative integer"), std::string::npos)
        << bad.dump();
  }
  j = OneCamera();
  j["images"][0]["path"] = 7;
  EXPECT_NE(ErrorOf(j).find("images[0] needs"), std::string::npos);
}

}  // namespace
}  // namespace test3r::recon
