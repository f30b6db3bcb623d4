#include "test3r/synth/synth.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r::synth {
namespace {

SynthOptions Small(Style style = Style::kMixed) {
  SynthOptions o;
  o.scenes = 2;
  o.views = 3;
  o.seed = 7;
  o.style = style;
  o.width = 64;
  o.height = 48;
  return o;
}

std::vector<std::pair<std::string, std::string>> DirBytes(const std::string& dir) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) {
      out.emplace_back(fs::relative(e.path(), dir).string(), ReadFile(e.path().string()));
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST(Synth, SameSeedSameBytesWhateverTheThreads) {
  const std::string a = testing::MakeTempDir("synth_a"), b = testing::MakeTempDir("synth_b");
  SynthOptions o = Small();
  o.threads = 1;
  WriteDataset(o, a);
  o.threads = 3;
  int calls = 0;
  WriteDataset(o, b, [&](int done, int total) {
    ++calls;
    EXPECT_LE(done, total);
    EXPECT_EQ(total, 6);
  });
  EXPECT_EQ(calls, 6);
  const auto fa = DirBytes(a), fb = DirBytes(b);
  ASSERT_EQ(fa.size(), 1u + 2 * (2 + 3 * 4));  // synth.json + per scene 2 splits + 12 files
  EXPECT_TRUE(fa == fb);
  EXPECT_TRUE(fs::exists(a + "/scene_001/seq-01/frame-000002.depth.proj.png"));
  EXPECT_EQ(ReadFile(a + "/scene_000/TestSplit.txt"), "sequence1\n");

  o.seed = 8;
  const std::string c = testing::MakeTempDir("synth_c");
  WriteDataset(o, c);
  EXPECT_NE(DirBytes(c)[5].second, fa[5].second);
  for (const auto& d : {a, b, c}) fs::remove_all(d);
}

TEST(Synth, SceneIndexIsIndependentOfTheSceneCount) {
  SynthOptions one = Small();
  one.scenes = 1;
  const std::vector<View> x = RenderScene(one, 1), y = RenderScene(Small(), 1);
  ASSERT_EQ(x.size(), y.size());
  EXPECT_EQ(cv::norm(x[0].rgb, y[0].rgb, cv::NORM_INF), 0);
}

// Every depth is a point of the room, and the points of one view land at the same depth where
// another view sees them: poses, intrinsics and depths agree.
TEST(Synth, DepthsAndPosesAreConsistentAcrossViews) {
  SynthOptions o = Small();
  o.width = 96;
  o.height = 72;
  const SceneSpec scene = MakeScene(o.seed, 0, o.style);
  const std::vector<View> views = RenderScene(o, 0);
  ASSERT_EQ(views.size(), 3u);
  auto world = [](const View& v, int i, int j) {
    const Pose& m = v.camera.cam_to_world;
    const double d = v.depth.at<float>(j, i);
    const double x = (i - v.camera.cx) / v.camera.fx * d, y = (j - v.camera.cy) / v.camera.fy * d;
    return Vec3{m[0] * x + m[1] * y + m[2] * d + m[3], m[4] * x + m[5] * y + m[6] * d + m[7],
                m[8] * x + m[9] * y + m[10] * d + m[11]};
  };
  int seen = 0, agree = 0;
  const View& a = views[0];
  const View& b = views[1];
  for (int j = 0; j < a.depth.rows; j += 3) {
    for (int i = 0; i < a.depth.cols; i += 3) {
      const float d = a.depth.at<float>(j, i);
      ASSERT_TRUE(d > 0.05f && d < 10.0f) << d;
      const Vec3 p = world(a, i, j);
      for (int k = 0; k < 3; ++k) {
        EXPECT_GE(p[k], scene.room_min[k] - 1e-3);
        EXPECT_LE(p[k], scene.room_max[k] + 1e-3);
      }
      // Into view b (inverse of its rigid cam-to-world).
      const Pose& m = b.camera.cam_to_world;
      const Vec3 q{p[0] - m[3], p[1] - m[7], p[2] - m[11]};
      const double x = m[0] * q[0] + m[4] * q[1] + m[8] * q[2];
      const double y = m[1] * q[0] + m[5] * q[1] + m[9] * q[2];
      const double z = m[2] * q[0] + m[6] * q[1] + m[10] * q[2];
      if (z <= 0) continue;
      const int u = static_cast<int>(std::lround(b.camera.fx * x / z + b.camera.cx));
      const int v = static_cast<int>(std::lround(b.camera.fy * y / z + b.camera.cy));
      if (u < 0 || v < 0 || u >= b.depth.cols || v >= b.depth.rows) continue;
      ++seen;
      if (std::abs(b.depth.at<float>(v, u) - z) < 0.02 * z) ++agree;
    }
  }
  const int total = ((a.depth.rows + 2) / 3) * ((a.depth.cols + 2) / 3);
  EXPECT_GT(seen, total / 3) << "the views barely overlap";
  EXPECT_GT(agree, seen / 2) << "reprojected depths disagree";
}

double MeanGradient(const cv::Mat& rgb) {
  cv::Mat grey, gx, gy;
  cv::cvtColor(rgb, grey, cv::COLOR_RGB2GRAY);
  cv::Sobel(grey, gx, CV_32F, 1, 0);
  cv::Sobel(grey, gy, CV_32F, 0, 1);
  return cv::mean(cv::abs(gx))[0] + cv::mean(cv::abs(gy))[0];
}

TEST(Synth, StylesLookDifferent) {
  double pastel = 0, contrast = 0;
  for (int s = 0; s < 2; ++s) {
    for (const View& v : RenderScene(Small(Style::kPastel), s)) pastel += MeanGradient(v.rgb);
    for (const View& v : RenderScene(Small(Style::kContrast), s)) contrast += MeanGradient(v.rgb);
  }
  EXPECT_GT(contrast, 2 * pastel);
  EXPECT_EQ(ParseStyle("pastel"), Style::kPastel);
  EXPECT_EQ(StyleName(Style::kContrast), "contrast");
  EXPECT_THROW(ParseStyle("neon"), Error);
}

TEST(Synth, RejectsBadOptions) {
  SynthOptions o = Small();
  o.views = 0;
  EXPECT_THROW(RenderScene(o, 0), Error);
  o = Small();
  o.focal_min = 2;
  o.focal_max = 1;
  EXPECT_THROW(RenderScene(o, 0), Error);
  o = Small();
  o.width = 4;
  EXPECT_THROW(RenderScene(o, 0), Error);
}

TEST(Synth, RendersTrainingSizedViewsQuickly) {
  SynthOptions o;
  o.scenes = 1;
  o.views = 16;
  o.width = 128;
  o.height = 96;
  const auto start = std::chrono::steady_clock::now();
  const std::vector<View> views = RenderScene(o, 0);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  std::printf("16 views of 128x96: %.1f ms\n", ms);
  EXPECT_EQ(views.size(), 16u);
  EXPECT_LT(ms, 5000);
}

}  // namespace
}  // namespace test3r::synth
