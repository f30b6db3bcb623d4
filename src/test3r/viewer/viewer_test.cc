#include "test3r/viewer/viewer.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"
#include "test3r/viewer/internal.h"
#include "test3r/viewer/scene_adapter.h"

namespace test3r::viewer {
namespace {

using nlohmann::json;

std::string DecodeBase64(const std::string& text) {
  std::string out;
  uint32_t buffer = 0;
  int bits = 0;
  for (char c : text) {
    int v;
    if (c >= 'A' && c <= 'Z')
      v = c - 'A';
    else if (c >= 'a' && c <= 'z')
      v = c - 'a' + 26;
    else if (c >= '0' && c <= '9')
      v = c - '0' + 52;
    else if (c == '+')
      v = 62;
    else if (c == '/')
      v = 63;
    else
      break;  // padding
    buffer = (buffer << 6) | v;
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out += static_cast<char>((buffer >> bits) & 0xff);
    }
  }
  return out;
}

template <typename T>
std::vector<T> DecodeArray(const json& text) {
  const std::string bytes = DecodeBase64(text.get<std::string>());
  std::vector<T> values(bytes.size() / sizeof(T));
  std::memcpy(values.data(), bytes.data(), values.size() * sizeof(T));
  return values;
}

// The JSON block the page embeds.
json PageData(const std::string& html) {
  const std::string open = "<script type=\"application/json\" id=\"test3r-data\">";
  const size_t begin = html.find(open);
  EXPECT_NE(begin, std::string::npos);
  const size_t end = html.find("</script>", begin);
  return json::parse(html.substr(begin + open.size(), end - begin - open.size()));
}

ViewerCamera Camera(const std::string& name) {
  ViewerCamera c;
  c.name = name;
  c.cam_to_world = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  c.fx = c.fy = 50;
  c.cx = 32;
  c.cy = 24;
  c.width = 64;
  c.height = 48;
  return c;
}

// n points over two cameras, confidence i % 7 + 0.5.
ViewerScene SmallScene(size_t n) {
  ViewerScene s;
  s.cameras = {Camera("a.png"), Camera("b.png")};
  for (size_t i = 0; i < n; ++i) {
    s.xyz.insert(s.xyz.end(), {float(i), float(i) * 0.5f, 2.0f});
    s.rgb.insert(s.rgb.end(), {uint8_t(i), uint8_t(2 * i), uint8_t(3 * i)});
    s.confidence.push_back(float(i % 7) + 0.5f);
    s.image_index.push_back(i % 3 == 0 ? 1 : 0);
  }
  s.run_info = {{"images", 2}, {"alignment", {{"loss", 0.25}}}};
  return s;
}

TEST(ViewerEncoding, Base64MatchesRfc4648) {
  EXPECT_EQ(detail::EncodeBase64(""), "");
  EXPECT_EQ(detail::EncodeBase64("f"), "Zg==");
  EXPECT_EQ(detail::EncodeBase64("fo"), "Zm8=");
  EXPECT_EQ(detail::EncodeBase64("foo"), "Zm9v");
  EXPECT_EQ(detail::EncodeBase64("foob"), "Zm9vYg==");
  EXPECT_EQ(detail::EncodeBase64("fooba"), "Zm9vYmE=");
  EXPECT_EQ(detail::EncodeBase64("foobar"), "Zm9vYmFy");
  EXPECT_EQ(detail::EncodeBase64(std::string("\xff\xfe\x00", 3)), "//4A");
}

TEST(ViewerEncoding, SubsamplesUniformlyOnlyAboveTheCap) {
  EXPECT_EQ(detail::SubsampleIndices(5, 5), (std::vector<size_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(detail::SubsampleIndices(10, 4), (std::vector<size_t>{0, 2, 5, 7}));
  const std::vector<size_t> big = detail::SubsampleIndices(1000003, 500000);
  ASSERT_EQ(big.size(), 500000u);
  for (size_t k = 1; k < big.size(); ++k) {
    ASSERT_GT(big[k], big[k - 1]);
    ASSERT_LE(big[k] - big[k - 1], 3u);
  }
  EXPECT_LT(big.back(), 1000003u);
}

TEST(ViewerEncoding, EscapesScriptEndInsideJson) {
  EXPECT_EQ(detail::EscapeForScript(R"({"a":"</script>"})"), R"({"a":"\u003c/script>"})");
}

TEST(ViewerAssets, EmbedsThreeWithoutRelativeImports) {
  const std::string_view three = detail::AssetBytes("three");
  EXPECT_NE(three.find("from 'three/core'"), std::string_view::npos);
  EXPECT_EQ(three.find("./three.core.js"), std::string_view::npos);
  EXPECT_GT(detail::AssetBytes("three/core").size(), 100000u);
  EXPECT_NE(
      detail::AssetBytes("three/addons/controls/OrbitControls.js").find("class OrbitControls"),
      std::string_view::npos);
  EXPECT_NE(detail::AssetBytes("page.html").find("{{DATA}}"), std::string_view::npos);
  EXPECT_THROW(detail::AssetBytes("nope.js"), Error);
}

TEST(ViewerAssets, ThreeIsThePinnedVersion) {
  const char* source = std::getenv("TEST3R_SOURCE_DIR");
  if (!source) GTEST_SKIP() << "TEST3R_SOURCE_DIR is not set (CTest sets it)";
  const json package = json::parse(ReadFile(std::string(source) + "/viewer/package.json"));
  EXPECT_EQ(package["dependencies"]["three"].get<std::string>(), detail::ThreeVersion());
}

TEST(ViewerHtml, EmbedsEveryPointGroupedByImageMostConfidentFirst) {
  const ViewerScene scene = SmallScene(50);
  const std::string html = ViewerHtml(scene);
  for (const char* placeholder : {"{{TITLE}}", "{{MODULES}}", "{{DATA}}"})
    EXPECT_EQ(html.find(placeholder), std::string::npos) << placeholder;
  EXPECT_EQ(html.find("<script src"), std::string::npos);  // nothing to fetch
  EXPECT_EQ(html.find("<link"), std::string::npos);
  EXPECT_NE(html.find("<textarea data-module=\"three\">"), std::string::npos);
  EXPECT_NE(html.find("<textarea data-module=\"three/addons/controls/OrbitControls.js\">"),
            std::string::npos);

  const json data = PageData(html);
  EXPECT_EQ(data["threshold"].get<double>(), 3.0);
  ASSERT_EQ(data["scenes"].size(), 1u);
  const json& s = data["scenes"][0];
  EXPECT_EQ(s["pointsTotal"].get<size_t>(), 50u);
  const auto counts = s["imageCounts"].get<std::vector<size_t>>();
  ASSERT_EQ(counts.size(), 2u);
  EXPECT_EQ(counts[1], 17u);  // i % 3 == 0 for i < 50
  EXPECT_EQ(counts[0], 33u);
  const auto conf = DecodeArray<float>(s["conf"]);
  const auto xyz = DecodeArray<float>(s["xyz"]);
  const auto rgb = DecodeArray<uint8_t>(s["rgb"]);
  ASSERT_EQ(conf.size(), 50u);
  ASSERT_EQ(xyz.size(), 150u);
  ASSERT_EQ(rgb.size(), 150u);
  for (size_t k = 1; k < 33; ++k) EXPECT_GE(conf[k - 1], conf[k]);
  for (size_t k = 34; k < 50; ++k) EXPECT_GE(conf[k - 1], conf[k]);
  // Each point keeps its own coordinates, colour and confidence.
  for (size_t k = 0; k < 50; ++k) {
    const size_t i = static_cast<size_t>(xyz[3 * k]);
    EXPECT_EQ(xyz[3 * k + 1], float(i) * 0.5f);
    EXPECT_EQ(rgb[3 * k + 2], uint8_t(3 * i));
    EXPECT_EQ(conf[k], float(i % 7) + 0.5f);
    EXPECT_EQ(k < 33, i % 3 != 0);
  }
  EXPECT_EQ(s["cameras"][1]["name"], "b.png");
  EXPECT_EQ(s["run"]["alignment"]["loss"].get<double>(), 0.25);
}

TEST(ViewerHtml, CountsPointsAboveTheThresholdInFloat32) {
  ViewerScene scene = SmallScene(14);    // confidences 0.5 .. 6.5, twice
  EXPECT_EQ(PointsAbove(scene, 3), 8u);  // 3.5, 4.5, 5.5, 6.5
  EXPECT_EQ(PointsAbove(scene, 3.5), 6u);
  scene.confidence[0] = 2.7f;  // float(2.7) > 2.7 in double, but not in float32
  EXPECT_EQ(PointsAbove(scene, 2.7), 8u);
}

TEST(ViewerHtml, SubsamplesToTheCap) {
  ViewerOptions options;
  options.max_points = 10;
  const json s = PageData(ViewerHtml(SmallScene(100), options))["scenes"][0];
  EXPECT_EQ(s["pointsTotal"].get<size_t>(), 100u);
  const auto counts = s["imageCounts"].get<std::vector<size_t>>();
  EXPECT_EQ(counts[0] + counts[1], 10u);
  EXPECT_EQ(DecodeArray<float>(s["conf"]).size(), 10u);
}

TEST(ViewerHtml, KeepsRunInfoAndTitleFromBreakingThePage) {
  ViewerScene scene = SmallScene(3);
  scene.run_info["note"] = "</script><script>alert(1)</script> {{DATA}}";
  ViewerOptions options;
  options.title = "<b>x</b> {{MODULES}}";
  const std::string html = ViewerHtml(scene, options);
  const std::string templ(detail::AssetBytes("page.html"));
  auto count = [](const std::string& text, const std::string& what) {
    size_t n = 0;
    for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
    return n;
  };
  EXPECT_EQ(count(html, "</script>"), count(templ, "</script>"));
  EXPECT_NE(html.find("<title>&lt;b&gt;x&lt;/b&gt; {{MODULES}}</title>"), std::string::npos);
  const json data = PageData(html);
  EXPECT_EQ(data["scenes"][0]["run"]["note"], "</script><script>alert(1)</script> {{DATA}}");
  EXPECT_EQ(data["title"], "<b>x</b> {{MODULES}}");
}

TEST(ViewerHtml, ZeroPointsIsAValidPage) {
  ViewerScene scene = SmallScene(0);
  const json s = PageData(ViewerHtml(scene))["scenes"][0];
  EXPECT_EQ(s["pointsTotal"].get<size_t>(), 0u);
  EXPECT_EQ(s["conf"], "");
}

TEST(ViewerHtml, RejectsInconsistentScenes) {
  auto message = [](const ViewerScene& s) {
    try {
      ViewerHtml(s);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  ViewerScene s = SmallScene(5);
  s.rgb.pop_back();
  EXPECT_NE(message(s).find("15 coordinates"), std::string::npos) << message(s);
  s = SmallScene(5);
  s.image_index[4] = 2;
  EXPECT_NE(message(s).find("point 4 has image index 2 but there are 2 cameras"), std::string::npos)
      << message(s);
  s = SmallScene(5);
  s.xyz[7] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_NE(message(s).find("point 2 has a non-finite coordinate"), std::string::npos)
      << message(s);
  s = SmallScene(5);
  s.cameras[0].fx = 0;
  EXPECT_NE(message(s).find("camera 0 has focal 0"), std::string::npos) << message(s);
  ViewerOptions options;
  options.conf_threshold = std::numeric_limits<double>::infinity();
  EXPECT_THROW(ViewerHtml(SmallScene(2), options), Error);
}

TEST(ViewerHtml, EmbedsTheMeshWholeAndChecksItsTriangles) {
  ViewerScene s = SmallScene(5);
  EXPECT_TRUE(PageData(ViewerHtml(s))["scenes"][0]["mesh"].is_null());
  s.mesh = ViewerMesh{{0, 0, 2, 1, 0, 2, 0, 1, 2, 1, 1, 2},
                      {9, 9, 9, 8, 8, 8, 7, 7, 7, 6, 6, 6},
                      {0, 1, 2, 2, 1, 3}};
  const json mesh = PageData(ViewerHtml(s))["scenes"][0]["mesh"];
  EXPECT_EQ(DecodeArray<float>(mesh["xyz"]), s.mesh->xyz);
  EXPECT_EQ(DecodeArray<uint8_t>(mesh["rgb"]), s.mesh->rgb);
  EXPECT_EQ(DecodeArray<uint32_t>(mesh["triangles"]), s.mesh->triangles);
  s.mesh->triangles[4] = 4;
  try {
    ViewerHtml(s);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("mesh triangle 1 names vertex 4 of 4"), std::string::npos)
        << e.what();
  }
  s.mesh->triangles.pop_back();
  EXPECT_THROW(ViewerHtml(s), Error);
}

TEST(ViewerHtml, WritesAtomically) {
  const std::string dir = testing::MakeTempDir("viewer");
  const ViewerScene scene = SmallScene(20);
  WriteViewerHtml(dir + "/viewer.html", scene);
  EXPECT_EQ(ReadFile(dir + "/viewer.html"), ViewerHtml(scene));
  ViewerScene bad = scene;
  bad.image_index[0] = -1;
  EXPECT_THROW(WriteViewerHtml(dir + "/bad.html", bad), Error);
  EXPECT_THROW(WriteViewerHtml(dir + "/missing/viewer.html", scene), Error);
  size_t files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 1u);  // no half-written or temporary file
}

TEST(ComparisonHtml, EmbedsEveryScenesMetricsAndGroundTruth) {
  const ViewerScene a = SmallScene(30), b = SmallScene(12);
  ComparisonPage page;
  page.scenes = {{"DUSt3R", &a}, {"DUSt3R + Test3R", &b}};
  page.metrics.columns = {"method", "Acc"};
  page.metrics.rows = {{std::string("DUSt3R"), 0.85}, {std::string("DUSt3R + Test3R"), 1.66}};
  page.ground_truth = PointCloud{std::vector<float>(3 * 40, 1.0f), {}};
  ViewerOptions options;
  options.max_points = 25;
  const json data = PageData(ComparisonHtml(page, options));
  ASSERT_EQ(data["scenes"].size(), 2u);
  EXPECT_EQ(data["scenes"][1]["name"], "DUSt3R + Test3R");
  EXPECT_EQ(DecodeArray<float>(data["scenes"][0]["conf"]).size(), 25u);
  EXPECT_EQ(DecodeArray<float>(data["scenes"][1]["conf"]).size(), 12u);
  EXPECT_EQ(data["metrics"]["rows"][1][1].get<double>(), 1.66);
  EXPECT_EQ(data["groundTruth"]["pointsTotal"].get<size_t>(), 40u);
  EXPECT_EQ(DecodeArray<float>(data["groundTruth"]["xyz"]).size(), 75u);

  page.metrics.rows[1].pop_back();
  EXPECT_THROW(ComparisonHtml(page), Error);
  page.metrics.rows[1].push_back(1.0);
  page.scenes[0].scene = nullptr;
  EXPECT_THROW(ComparisonHtml(page), Error);
  EXPECT_THROW(ComparisonHtml(ComparisonPage{}), Error);
}

TEST(SceneAdapter, KeepsFinitePointsWithTheirConfidenceCameraAndThumbnail) {
  align::Scene scene;
  std::vector<image::Image> images;
  const int h = 3, w = 4;
  scene.poses_c2w = torch::eye(4).repeat({2, 1, 1});
  scene.poses_c2w[1][0][3] = 0.5;
  scene.focals = torch::tensor({40.0, 42.0});
  scene.principal_points = torch::tensor({{2.0, 1.5}, {2.0, 1.5}});
  for (int i = 0; i < 2; ++i) {
    at::Tensor pts = torch::rand({h, w, 3}) + 1;
    at::Tensor conf = torch::arange(h * w, torch::kFloat32).reshape({h, w}) * 0.5 + 1;  // 1 .. 6.5
    if (i == 1) pts[0][0][2] = std::numeric_limits<float>::quiet_NaN();
    scene.pts3d.push_back(pts);
    scene.conf.push_back(conf);
    scene.masks.push_back(conf > 3.0);
    scene.depthmaps.push_back(torch::ones({h, w}));
    image::Image im;
    im.rgb = torch::full({h, w, 3}, 40 * (i + 1), torch::kUInt8);
    im.height = h;
    im.width = w;
    im.path = "/photos/view" + std::to_string(i) + ".jpg";
    images.push_back(im);
  }
  const ViewerScene v = MakeViewerScene(scene, images, {{"images", 2}});
  ASSERT_EQ(v.num_points(), 23u);  // 24 pixels, one NaN point
  ASSERT_EQ(v.cameras.size(), 2u);
  EXPECT_EQ(v.cameras[1].name, "view1.jpg");
  EXPECT_EQ(v.cameras[1].fx, 42.0);
  EXPECT_EQ(v.cameras[1].cam_to_world[3], 0.5);
  EXPECT_EQ(v.cameras[0].width, w);
  ASSERT_GE(v.cameras[0].thumbnail_jpeg.size(), 2u);
  EXPECT_EQ(v.cameras[0].thumbnail_jpeg.substr(0, 2), "\xff\xd8");
  EXPECT_EQ(v.rgb[3 * 22], 80);
  EXPECT_EQ(v.image_index[22], 1);
  EXPECT_EQ(v.run_info["images"], 2);
  // What scene.ply holds: the masked, finite points. The NaN pixel (conf 1) is not masked.
  int64_t masked = 0;
  for (const auto& m : scene.masks) masked += m.sum().item<int64_t>();
  EXPECT_EQ(PointsAbove(v, 3.0), static_cast<size_t>(masked));

  images.pop_back();
  EXPECT_THROW(MakeViewerScene(scene, images), Error);
}

// A degenerate camera (focal 0, as upstream's clipped estimate gives for a weak model) keeps the
// page usable: a nominal frustum, and the camera's name says why.
TEST(SceneAdapter, DegenerateCamerasGetANominalFrustum) {
  align::Scene scene;
  scene.poses_c2w = torch::eye(4).unsqueeze(0);
  scene.focals = torch::zeros({1});
  scene.principal_points = torch::tensor({{2.0, 1.5}});
  scene.pts3d.push_back(torch::rand({3, 4, 3}) + 1);
  scene.conf.push_back(torch::full({3, 4}, 5.0f));
  image::Image im;
  im.height = 3;
  im.width = 4;
  const ViewerScene v = MakeViewerScene(scene, {im});
  ASSERT_EQ(v.cameras.size(), 1u);
  EXPECT_GT(v.cameras[0].fx, 0);
  EXPECT_NE(v.cameras[0].name.find("degenerate camera"), std::string::npos);
  EXPECT_NO_THROW(ViewerHtml(v));
}

}  // namespace
}  // namespace test3r::viewer

namespace test3r::viewer {
namespace {

TEST(ViewerLinks, LinksEachPageWithItsEscapedCaption) {
  const std::string html =
      LinksHtml("demo <scenes>", {{"in-domain", "in_domain/index.html", "Acc 0.1 & <b>"},
                                  {"shifted", "shifted/index.html", ""}});
  EXPECT_NE(html.find("<title>demo &lt;scenes&gt;</title>"), std::string::npos) << html;
  EXPECT_NE(html.find("<a href=\"in_domain/index.html\">in-domain</a>"), std::string::npos);
  EXPECT_NE(html.find("<pre>Acc 0.1 &amp; &lt;b&gt;</pre>"), std::string::npos) << html;
  EXPECT_NE(html.find("<a href=\"shifted/index.html\">shifted</a>"), std::string::npos);
  EXPECT_EQ(html.find("<pre></pre>"), std::string::npos) << html;
}

}  // namespace
}  // namespace test3r::viewer
