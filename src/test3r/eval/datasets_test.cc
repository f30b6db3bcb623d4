#include "test3r/eval/datasets.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "test3r/eval/datasets_testing.h"
#include "test3r/synth/synth.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/testing.h"

namespace fs = std::filesystem;

namespace test3r::eval {
namespace {

class TempDir {
 public:
  TempDir() : path(test3r::testing::MakeTempDir("eval_data")) {}
  ~TempDir() { fs::remove_all(path); }
  std::string path;
};

DatasetOptions At(const std::string& root, int size = 512) {
  DatasetOptions o;
  o.root = root;
  o.size = size;
  o.patch_size = 16;
  return o;
}

TEST(SevenScenes, TestSplitKeyframesUnitsAndCrop) {
  TempDir d;
  testing::WriteSevenScenes(d.path, 401);
  auto ds = Dataset::Open(DatasetKind::kSevenScenes, At(d.path));
  ASSERT_EQ(ds->scenes(), (std::vector<std::string>{"chess/seq-01", "chess/seq-03"}));
  const EvalScene s = ds->Load(1);
  ASSERT_EQ(s.images.size(), 3u);  // frames 0, 200, 400
  EXPECT_EQ(s.name, "chess/seq-03");
  EXPECT_NE(s.sources[2].find("frame-000400.color.png"), std::string::npos);
  const image::Image& im = s.images[0];
  EXPECT_EQ(im.width, 512);
  EXPECT_EQ(im.height, 384);
  ASSERT_EQ(s.depths[0].size(), cv::Size(512, 384));
  EXPECT_EQ(s.depths[0].at<float>(0, 0), 0.0f);  // 65535
  EXPECT_EQ(s.depths[0].at<float>(0, 1), 0.0f);  // 12 m (nearest of (1, 0))
  EXPECT_NEAR(s.depths[0].at<float>(100, 200), (1000 + 250 + 125) / 1000.0, 1e-6);
  EXPECT_NEAR(s.intrinsics[0][0], 525 * 0.8, 1e-4);  // 640 -> 512
  // COLMAP's pixel-corner convention in the rescale: (320 + 0.5) * 0.8 - 0.5.
  EXPECT_NEAR(s.intrinsics[0][2], 255.9, 1e-4);
  EXPECT_NEAR(s.intrinsics[0][5], 191.9, 1e-4);
  EXPECT_DOUBLE_EQ(s.poses[2][3], 0.2);

  DatasetOptions small = At(d.path, 224);
  small.scenes = {"chess"};
  small.max_views = 2;
  const EvalScene t = Dataset::Open(DatasetKind::kSevenScenes, small)->Load(0);
  ASSERT_EQ(t.images.size(), 2u);
  EXPECT_EQ(t.images[0].width, 224);
  EXPECT_EQ(t.depths[0].size(), cv::Size(224, 224));
  EXPECT_NEAR(t.intrinsics[0][2], 111.9, 1e-4);  // the centre crop of 512x384
  EXPECT_NEAR(t.intrinsics[0][4], 420, 1e-4);
  // Pixel (0, 0) of the 224 crop is (144, 80) of 512x384, i.e. (180, 100) of the original.
  EXPECT_NEAR(t.depths[0].at<float>(0, 0), (1000 + 180 + 100) / 1000.0, 1e-6);

  DatasetOptions train = At(d.path);
  train.split = "train";
  EXPECT_EQ(Dataset::Open(DatasetKind::kSevenScenes, train)->scenes(),
            (std::vector<std::string>{"chess/seq-02"}));
  EXPECT_THROW(Dataset::Open(DatasetKind::kSevenScenes, train)->Load(0), Error);  // not on disk
  DatasetOptions missing = At(d.path);
  missing.scenes = {"office"};
  EXPECT_THROW(Dataset::Open(DatasetKind::kSevenScenes, missing), Error);
  EXPECT_THROW(Dataset::Open(DatasetKind::kNrgbd, At(d.path)), Error);
}

TEST(Nrgbd, StrideNanPosesAndOpenGlAxes) {
  TempDir d;
  testing::WriteNrgbd(d.path, 5);
  auto ds = Dataset::Open(DatasetKind::kNrgbd, At(d.path));
  ASSERT_EQ(ds->scenes(), std::vector<std::string>{"kitchen"});
  const EvalScene s = ds->Load(0);
  ASSERT_EQ(s.images.size(), 3u);  // stride min(500, 5 / 2) = 2: frames 0, 2, 4
  EXPECT_NE(s.sources[1].find("img2.png"), std::string::npos);
  EXPECT_NEAR(s.depths[1].at<float>(10, 10), 2.02, 1e-6);
  EXPECT_NEAR(s.intrinsics[0][0], 554.2562584220408 * 0.8, 1e-4);
  // GL -> CV: columns 1 and 2 negated.
  const Pose& p = s.poses[2];
  EXPECT_DOUBLE_EQ(p[0], 1);
  EXPECT_DOUBLE_EQ(p[5], -0.6);
  EXPECT_DOUBLE_EQ(p[6], 0.8);
  EXPECT_DOUBLE_EQ(p[9], -0.8);
  EXPECT_DOUBLE_EQ(p[10], -0.6);
  EXPECT_DOUBLE_EQ(p[3], 4);

  DatasetOptions every = At(d.path);
  every.keyframe_every = 1;
  const EvalScene all = Dataset::Open(DatasetKind::kNrgbd, every)->Load(0);
  ASSERT_EQ(all.images.size(), 5u);
  EXPECT_DOUBLE_EQ(all.poses[1][0], 1);  // nan pose -> identity (then axis flip)
  EXPECT_DOUBLE_EQ(all.poses[1][5], -1);
}

TEST(Synthetic, ReadsWhatSynthWrites) {
  TempDir d;
  synth::SynthOptions o;
  o.scenes = 2;
  o.views = 3;
  o.width = 64;
  o.height = 48;
  synth::WriteDataset(o, d.path);
  auto ds = Dataset::Open(DatasetKind::kSynthetic, At(d.path, 128));
  ASSERT_EQ(ds->scenes(), (std::vector<std::string>{"scene_000/seq-01", "scene_001/seq-01"}));
  const EvalScene s = ds->Load(1);
  ASSERT_EQ(s.images.size(), 3u);
  EXPECT_EQ(s.images[0].width, 128);
  EXPECT_EQ(s.images[0].height, 96);
  const std::vector<synth::View> views = synth::RenderScene(o, 1);
  EXPECT_NEAR(s.intrinsics[2][0], 2 * views[2].camera.fx, 1e-5);
  EXPECT_NEAR(s.intrinsics[2][2], 64.5, 1e-5);  // (32 + 0.5) * 2 - 0.5
  for (int k = 0; k < 16; ++k) EXPECT_NEAR(s.poses[2][k], views[2].camera.cam_to_world[k], 1e-8);
  // Upsampled 2x by nearest neighbour: network pixel (2i, 2j) holds original pixel (i, j).
  EXPECT_NEAR(s.depths[2].at<float>(40, 60), views[2].depth.at<float>(20, 30), 6e-4);
  // Network pixel (64, 48) looks along original (31.75, 23.75) with the depth of pixel (32, 24).
  std::vector<float> pts;
  std::vector<uint8_t> valid;
  DepthToWorld(s.depths[0], s.intrinsics[0], s.poses[0], &pts, &valid);
  const size_t centre = 48 * 128 + 64;
  const synth::Camera& c = views[0].camera;
  const double z = views[0].depth.at<float>(24, 32);
  const Point3 ref =
      Transform(c.cam_to_world, {(31.75 - c.cx) / c.fx * z, (23.75 - c.cy) / c.fy * z, z});
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(pts[3 * centre + k], ref[k], 1e-3);
  EXPECT_TRUE(valid[centre]);
}

TEST(Dtu, RmvdSampleListPfmDepthAndViewOrder) {
  TempDir d;
  testing::WriteDtu(d.path);
  DatasetOptions o = At(d.path, 128);
  auto ds = Dataset::Open(DatasetKind::kDtu, o);
  ASSERT_EQ(ds->scenes(), (std::vector<std::string>{"scan1/key000000", "scan1/key000002"}));
  const EvalScene s = ds->Load(0);
  ASSERT_EQ(s.images.size(), 4u);
  EXPECT_EQ(s.key_view, 0);
  EXPECT_NE(s.sources[0].find("00000000.png"), std::string::npos);
  EXPECT_NE(s.sources[1].find("00000002.png"), std::string::npos);  // the sample's order
  EXPECT_EQ(s.images[0].width, 128);
  ASSERT_EQ(s.key_depth.size(), cv::Size(160, 120));
  EXPECT_EQ(s.key_depth.at<float>(0, 0), 0.0f);  // inf -> invalid
  EXPECT_NEAR(s.key_depth.at<float>(119, 10), testing::DtuDepthMm(10, 119) / 1000, 1e-6);

  o.max_views = 2;
  o.scenes = {"scan1/key000002"};
  const EvalScene t = Dataset::Open(DatasetKind::kDtu, o)->Load(0);
  ASSERT_EQ(t.images.size(), 2u);
  EXPECT_NE(t.sources[0].find("00000002.png"), std::string::npos);
  EXPECT_NE(t.sources[1].find("00000000.png"), std::string::npos);

  o.sample_list = d.path + "/nope.pickle";
  EXPECT_THROW(Dataset::Open(DatasetKind::kDtu, o), Error);
  WriteFileAtomic(d.path + "/bad.pickle", "\x80\x04K\x01.");
  o.sample_list = d.path + "/bad.pickle";
  EXPECT_THROW(Dataset::Open(DatasetKind::kDtu, o), Error);
}

TEST(Eth3d, RawFloatDepthAtTheImageSize) {
  TempDir d;
  testing::WriteEth3d(d.path);
  auto ds = Dataset::Open(DatasetKind::kEth3d, At(d.path, 64));
  ASSERT_EQ(ds->scenes(), std::vector<std::string>{"courtyard/key000001"});
  const EvalScene s = ds->Load(0);
  ASSERT_EQ(s.images.size(), 3u);
  ASSERT_EQ(s.key_depth.size(), cv::Size(96, 64));
  EXPECT_EQ(s.key_depth.at<float>(0, 5), 0.0f);
  EXPECT_NEAR(s.key_depth.at<float>(63, 95), testing::Eth3dDepth(95, 63), 1e-6);
  // A depth file of the wrong size names the file.
  WriteFileAtomic(d.path + "/courtyard/ground_truth_depth/dslr_images/DSC_0001.JPG", "1234");
  try {
    ds->Load(0);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("DSC_0001.JPG"), std::string::npos) << e.what();
  }
}

TEST(Pfm, RoundTripAndMalformedFiles) {
  TempDir d;
  cv::Mat m(3, 4, CV_32FC1);
  for (int i = 0; i < 12; ++i) m.at<float>(i / 4, i % 4) = 0.5f * i;
  WriteFileAtomic(d.path + "/a.pfm", PfmBytes(m));
  const cv::Mat r = ReadPfm(d.path + "/a.pfm");
  EXPECT_EQ(cv::norm(m, r, cv::NORM_INF), 0);
  // Big-endian (positive scale), rows bottom-up: the first stored row is the last image row.
  std::string be = "Pf\n2 1\n1.0\n";
  for (float v : {1.0f, 2.0f}) {
    unsigned char b[4];
    std::memcpy(b, &v, 4);
    be += std::string{static_cast<char>(b[3]), static_cast<char>(b[2]), static_cast<char>(b[1]),
                      static_cast<char>(b[0])};
  }
  WriteFileAtomic(d.path + "/b.pfm", be);
  EXPECT_EQ(ReadPfm(d.path + "/b.pfm").at<float>(0, 1), 2.0f);
  for (const std::string& bad :
       {std::string("P6\n1 1\n-1\n...."), std::string("PF\n1 1\n-1\n0000"),
        std::string("Pf\n-1 1\n-1\n0000"), std::string("Pf\n2 2\n-1\n0000"),
        std::string("Pf\n1 1\n0\n0000"), std::string("Pf\n1 1")}) {
    WriteFileAtomic(d.path + "/c.pfm", bad);
    EXPECT_THROW(ReadPfm(d.path + "/c.pfm"), Error) << bad;
  }
}

TEST(CropResize, RejectsOffCentrePrincipalPoints) {
  cv::Mat rgb(480, 640, CV_8UC3, cv::Scalar(1, 2, 3)), depth(480, 640, CV_32FC1, cv::Scalar(1));
  Intrinsics k = {500, 0, 100, 0, 500, 240, 0, 0, 1};
  EXPECT_THROW(CropResizeView(512, 16, &rgb, &depth, &k), Error);
  // Off-centre but allowed: cropped symmetrically around (400, 240) first.
  k = {500, 0, 400, 0, 500, 240, 0, 0, 1};
  CropResizeView(512, 16, &rgb, &depth, &k);
  EXPECT_EQ(rgb.size(), cv::Size(512, 384));
  EXPECT_EQ(depth.size(), cv::Size(512, 384));
  // A portrait view becomes 384x512.
  cv::Mat prgb(640, 480, CV_8UC3, cv::Scalar(0)), pdepth(640, 480, CV_32FC1, cv::Scalar(1));
  Intrinsics pk = {500, 0, 240, 0, 500, 320, 0, 0, 1};
  CropResizeView(512, 16, &prgb, &pdepth, &pk);
  EXPECT_EQ(prgb.size(), cv::Size(384, 512));
}

}  // namespace
}  // namespace test3r::eval
