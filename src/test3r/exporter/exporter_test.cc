// Every export of a synthetic ground-truth scene read back: scene.npz, scene.ply, scene.glb, the
// COLMAP model (its points reproject onto their observations), cameras.json and the depth maps.

#include "test3r/exporter/exporter.h"

#include <gtest/gtest.h>
#include <tiny_gltf.h>
#include <torch/torch.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "test3r/align/geometry.h"
#include "test3r/align/scene_graph.h"
#include "test3r/align/synthetic_scene.h"
#include "test3r/io/npy.h"
#include "test3r/io/ply.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/util/output_folder.h"
#include "test3r/util/testing.h"
#include "test3r/viewer/scene_adapter.h"
#include "test3r/viewer/viewer.h"

namespace fs = std::filesystem;

namespace test3r::exporter {
namespace {

// The members of an uncompressed .npz (as io::SaveNpz writes them).
std::map<std::string, at::Tensor> ReadNpz(const std::string& path, const std::string& tmp_dir) {
  const std::string z = ReadFile(path);
  std::map<std::string, at::Tensor> out;
  size_t pos = 0;
  auto u32 = [&](size_t at) {
    uint32_t v;
    std::memcpy(&v, z.data() + at, 4);
    return v;
  };
  auto u16 = [&](size_t at) {
    uint16_t v;
    std::memcpy(&v, z.data() + at, 2);
    return v;
  };
  while (pos + 30 <= z.size() && u32(pos) == 0x04034b50) {
    const uint32_t size = u32(pos + 18);
    const uint16_t name_len = u16(pos + 26), extra = u16(pos + 28);
    std::string name = z.substr(pos + 30, name_len);
    const std::string data = z.substr(pos + 30 + name_len + extra, size);
    const std::string file = tmp_dir + "/member.npy";
    WriteFileAtomic(file, data);
    out[name.substr(0, name.size() - 4)] = io::LoadNpy(file);
    pos += 30 + name_len + extra + size;
  }
  return out;
}

std::string RelativeForTest(const std::string& path, const std::string& dir) {
  return fs::path(path).lexically_relative(fs::weakly_canonical(dir)).generic_string();
}

std::vector<std::string> DataLines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line))
    if (line.empty() || line[0] != '#') lines.push_back(line);
  return lines;
}

void LoadGlb(const std::string& path, tinygltf::Model* model) {
  const std::string bytes = ReadFile(path);
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromMemory(model, &err, &warn,
                                          reinterpret_cast<const unsigned char*>(bytes.data()),
                                          static_cast<unsigned>(bytes.size())))
      << path << ": " << err;
}

class Export : public ::testing::Test {
 protected:
  static constexpr int kN = 3, kH = 48, kW = 64;
  void SetUp() override {
    at::set_num_threads(1);
    dir_ = test3r::testing::MakeTempDir("t3export");
    const align::SyntheticScene s = align::MakeSyntheticScene(kN, align::MakePairs(kN), kH, kW, 1);
    focal_ = s.focal;
    scene_.poses_c2w = s.cams_to_world;
    scene_.focals = torch::full({kN}, focal_);
    scene_.principal_points = torch::tensor({kW / 2.0, kH / 2.0}).repeat({kN, 1});
    auto gen = at::make_generator<at::CPUGeneratorImpl>(9);
    for (int i = 0; i < kN; ++i) {
      scene_.depthmaps.push_back(s.depthmaps[i]);
      scene_.pts3d.push_back(
          align::DepthmapToPts3d(s.depthmaps[i], focal_, kW / 2.0, kH / 2.0, s.cams_to_world[i]));
      scene_.conf.push_back(1 + torch::randn({kH, kW}, gen).exp() * 2);
      scene_.masks.push_back(scene_.conf.back() > 3);
    }
    scene_.final_loss = 0.25;
    scene_.loss_curve = {0.5, 0.25};
    // Original 128x100, resized to 64x50 and centre-cropped to 64x48.
    for (int i = 0; i < kN; ++i) {
      image::Image im;
      im.height = kH;
      im.width = kW;
      im.original_width = 128;
      im.original_height = 100;
      im.scale_x = im.scale_y = 0.5;
      im.crop_y = 1;
      im.path = "/photos/view" + std::to_string(i) + ".jpg";
      im.rgb = torch::randint(0, 256, {kH, kW, 3}, gen, torch::kUInt8);
      images_.push_back(im);
    }
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Out() const { return dir_ + "/out"; }
  int64_t Masked() const {
    int64_t n = 0;
    for (const auto& m : scene_.masks) n += m.sum().item<int64_t>();
    return n;
  }
  std::string dir_;
  double focal_ = 0;
  align::Scene scene_;
  std::vector<image::Image> images_;
};

TEST_F(Export, WritesEveryFile) {
  const ExportSummary s = ExportScene(scene_, images_, Out());
  EXPECT_EQ(static_cast<int64_t>(s.points), Masked());
  for (const char* f :
       {"scene.npz", "scene.ply", "scene.glb", "cameras.json", "sparse/0/cameras.txt",
        "sparse/0/images.txt", "sparse/0/points3D.txt", "depth/000.npy", "depth/002.png",
        "conf/001.npy", "preview/000_depth.png", "preview/002_conf.png", "viewer.html"})
    EXPECT_TRUE(fs::exists(Out() + "/" + f)) << f;
  EXPECT_TRUE(fs::exists(Out() + "/transforms.json"));
  EXPECT_TRUE(fs::exists(Out() + "/nerfstudio_images/002.png"));  // the inputs were resized
  EXPECT_EQ(s.files.size(), 9u + 6u * kN);
  for (const auto& e : fs::recursive_directory_iterator(Out())) {  // no temporary left behind
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
    EXPECT_EQ(e.path().filename().string().find("unfinished"), std::string::npos) << e.path();
  }
  EXPECT_EQ(RecordedOutputs(Out()), s.files);  // the record lists exactly what was written
}

// viewer.html holds every point with its confidence; at the export threshold the page draws
// exactly scene.ply's points.
TEST_F(Export, ViewerPageCountsThePlyPointsAtTheExportThreshold) {
  ExportOptions o;
  o.min_conf_thr = 3;
  o.run_info = {{"images", kN}};
  const ExportSummary s = ExportScene(scene_, images_, Out(), o);
  const viewer::ViewerScene page = viewer::MakeViewerScene(scene_, images_);
  EXPECT_EQ(viewer::PointsAbove(page, o.min_conf_thr), s.points);
  EXPECT_GT(page.num_points(), s.points);  // the page also holds the points below the threshold
  const std::string html = ReadFile(Out() + "/viewer.html");
  EXPECT_NE(html.find("<html"), std::string::npos);
  o.viewer = false;
  fs::remove_all(Out());
  ExportScene(scene_, images_, Out(), o);
  EXPECT_FALSE(fs::exists(Out() + "/viewer.html"));
}

TEST_F(Export, NpzHoldsThePerImageArrays) {
  ExportScene(scene_, images_, Out());
  const auto a = ReadNpz(Out() + "/scene.npz", dir_);
  EXPECT_TRUE(a.at("pts3d_2").allclose(scene_.pts3d[2]));
  EXPECT_TRUE(a.at("depth_1").equal(scene_.depthmaps[1]));
  EXPECT_TRUE(a.at("conf_0").equal(scene_.conf[0]));
  EXPECT_TRUE(a.at("mask_0").equal(scene_.masks[0]));
  EXPECT_TRUE(a.at("rgb_1").equal(images_[1].rgb));
  EXPECT_TRUE(a.at("cams_to_world").allclose(scene_.poses_c2w));
  EXPECT_NEAR(a.at("focals")[1].item<double>(), focal_, 1e-4);
  EXPECT_EQ(a.at("intrinsics")[0][0][2].item<float>(), kW / 2.0f);
  EXPECT_EQ(a.at("image_shapes")[2][0].item<int64_t>(), kH);
  EXPECT_EQ(a.at("final_loss").item<double>(), 0.25);
  EXPECT_EQ(a.at("loss_curve").size(0), 2);
}

TEST_F(Export, PlyHasTheMaskedPoints) {
  ExportScene(scene_, images_, Out());
  const io::PointCloud ply = io::ReadPly(Out() + "/scene.ply");
  ASSERT_EQ(static_cast<int64_t>(ply.size()), Masked());
  ASSERT_EQ(ply.rgb.size(), 3 * ply.size());
  ASSERT_EQ(ply.confidence.size(), ply.size());
  // The first point is view 0's first masked pixel.
  const at::Tensor idx = scene_.masks[0].reshape({-1}).nonzero()[0][0];
  const at::Tensor p = scene_.pts3d[0].reshape({-1, 3})[idx.item<int64_t>()];
  for (int k = 0; k < 3; ++k) EXPECT_FLOAT_EQ(ply.xyz[k], p[k].item<float>());
  EXPECT_FLOAT_EQ(ply.confidence[0],
                  scene_.conf[0].reshape({-1})[idx.item<int64_t>()].item<float>());
  EXPECT_EQ(ply.rgb[0], images_[0].rgb.reshape({-1, 3})[idx.item<int64_t>()][0].item<uint8_t>());
}

TEST_F(Export, GlbHasPointsAndFrustaInTheDemoFrame) {
  ExportScene(scene_, images_, Out());
  tinygltf::Model model;
  ASSERT_NO_FATAL_FAILURE(LoadGlb(Out() + "/scene.glb", &model));
  ASSERT_EQ(model.meshes.size(), 2u);
  const auto& points = model.meshes[0].primitives[0];
  EXPECT_EQ(points.mode, TINYGLTF_MODE_POINTS);
  EXPECT_EQ(static_cast<int64_t>(model.accessors[points.attributes.at("POSITION")].count),
            Masked());
  EXPECT_EQ(model.accessors[points.attributes.at("COLOR_0")].componentType,
            TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE);
  const auto& lines = model.meshes[1].primitives[0];
  EXPECT_EQ(lines.mode, TINYGLTF_MODE_LINE);
  EXPECT_EQ(model.accessors[lines.indices].count, 16u * kN);
  // Camera 0's apex sits at the origin; its optical axis is +z and its image "up" is +y.
  const auto& acc = model.accessors[lines.attributes.at("POSITION")];
  const auto& view = model.bufferViews[acc.bufferView];
  const float* xyz = reinterpret_cast<const float*>(model.buffers[0].data.data() + view.byteOffset +
                                                    acc.byteOffset);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(xyz[k], 0.0f, 1e-5);
  EXPECT_GT(xyz[3 + 2], 0.0f);  // corner (0, 0): in front...
  EXPECT_GT(xyz[3 + 1], 0.0f);  // ...and above (image row 0 is the top)
}

TEST_F(Export, ColmapPointsReprojectOntoTheirObservations) {
  ExportOptions opt;
  opt.colmap_max_points = 500;
  const ExportSummary s = ExportScene(scene_, images_, Out(), opt);
  EXPECT_LE(s.colmap_points, 500u);
  EXPECT_GT(s.colmap_points, 250u);
  const auto cams = DataLines(ReadFile(Out() + "/sparse/0/cameras.txt"));
  ASSERT_EQ(cams.size(), static_cast<size_t>(kN));
  std::istringstream c0(cams[0]);
  int id, w, h;
  std::string model;
  double fx, fy, cx, cy;
  c0 >> id >> model >> w >> h >> fx >> fy >> cx >> cy;
  EXPECT_EQ(model, "PINHOLE");
  EXPECT_EQ(w, 128);
  EXPECT_EQ(h, 100);
  EXPECT_NEAR(fx, focal_ / 0.5, 1e-4);
  EXPECT_NEAR(cx, (kW / 2.0 + 0.5) / 0.5, 1e-6);
  EXPECT_NEAR(cy, (kH / 2.0 + 0.5 + 1) / 0.5, 1e-6);

  const auto ims = DataLines(ReadFile(Out() + "/sparse/0/images.txt"));
  ASSERT_EQ(ims.size(), 2u * kN);
  struct Cam {
    at::Tensor r, t;
    std::vector<std::array<double, 3>> obs;
  };
  std::map<int, Cam> by_id;
  for (int i = 0; i < kN; ++i) {
    std::istringstream in(ims[2 * i]);
    int image_id, cam_id;
    double qw, qx, qy, qz, tx, ty, tz;
    std::string name;
    in >> image_id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> cam_id >> name;
    EXPECT_EQ(name, "view" + std::to_string(i) + ".jpg");
    EXPECT_GE(qw, 0);
    Cam& cam = by_id[image_id];
    cam.r = align::QuatToRotmat(torch::tensor({qx, qy, qz, qw}, torch::kFloat64));
    cam.t = torch::tensor({tx, ty, tz}, torch::kFloat64);
    const at::Tensor w2c = scene_.poses_c2w[i].to(torch::kFloat64).inverse();
    EXPECT_LT((cam.r - w2c.narrow(0, 0, 3).narrow(1, 0, 3)).abs().max().item<double>(), 1e-6);
    std::istringstream obs(ims[2 * i + 1]);
    double x, y, pid;
    while (obs >> x >> y >> pid) cam.obs.push_back({x, y, pid});
  }
  const auto pts = DataLines(ReadFile(Out() + "/sparse/0/points3D.txt"));
  ASSERT_EQ(pts.size(), s.colmap_points);
  double worst = 0;
  for (const auto& line : pts) {
    std::istringstream in(line);
    double pid, x, y, z, r, g, b, err, image_id, idx;
    in >> pid >> x >> y >> z >> r >> g >> b >> err >> image_id >> idx;
    const Cam& cam = by_id.at(static_cast<int>(image_id));
    ASSERT_LT(idx, cam.obs.size());
    EXPECT_EQ(cam.obs[static_cast<size_t>(idx)][2], pid);
    const at::Tensor p = cam.r.mv(torch::tensor({x, y, z}, torch::kFloat64)) + cam.t;
    const double u = fx * p[0].item<double>() / p[2].item<double>() + cx;
    const double v = fy * p[1].item<double>() / p[2].item<double>() + cy;
    worst = std::max({worst, std::abs(u - cam.obs[static_cast<size_t>(idx)][0]),
                      std::abs(v - cam.obs[static_cast<size_t>(idx)][1])});
  }
  EXPECT_LT(worst, 2e-3);
}

TEST_F(Export, CamerasJsonAndDepthMapsReadBack) {
  ExportScene(scene_, images_, Out());
  const nlohmann::json j = nlohmann::json::parse(ReadFile(Out() + "/cameras.json"));
  ASSERT_EQ(j["images"].size(), static_cast<size_t>(kN));
  const auto& e = j["images"][1];
  EXPECT_EQ(e["path"], "/photos/view1.jpg");
  EXPECT_EQ(e["original_width"], 128);
  EXPECT_NEAR(e["K"][0][0].get<double>(), focal_, 1e-4);
  EXPECT_NEAR(e["K_original"][0][0].get<double>(), focal_ * 2, 1e-3);
  EXPECT_NEAR(e["K_original"][1][2].get<double>(), (kH / 2.0 + 0.5 + 1) / 0.5 - 0.5, 1e-6);
  EXPECT_EQ(j["final_loss"].get<double>(), 0.25);

  const cv::Mat png =
      cv::imread(Out() + "/" + e["depth_png"].get<std::string>(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(png.type(), CV_16U);
  const double scale = e["depth_png_scale"].get<double>();
  const at::Tensor d = scene_.depthmaps[1];
  EXPECT_NEAR(png.at<uint16_t>(10, 20) * scale, d[10][20].item<double>(), scale);
  EXPECT_TRUE(io::LoadNpy(Out() + "/" + e["depth_npy"].get<std::string>()).equal(d));
}

// A transforms.json value: the frame's own key, or the top-level one all frames share.
double Ns(const nlohmann::json& j, const nlohmann::json& frame, const char* key) {
  return (frame.contains(key) ? frame[key] : j.at(key)).get<double>();
}

at::Tensor Mat4Of(const nlohmann::json& m) {
  std::vector<double> v;
  for (const auto& row : m)
    for (const auto& x : row) v.push_back(x.get<double>());
  return torch::tensor(v, torch::kFloat64).reshape({4, 4});
}

// transforms.json against cameras.json and the COLMAP model: the same cameras under the
// documented changes (OpenCV -> OpenGL camera axes: y and z negated; principal point + 0.5, as
// COLMAP's; the network size instead of COLMAP's original size), and a scene point projects
// onto the centre of the pixel it came from under nerfstudio's own convention.
TEST_F(Export, TransformsJsonIsTheCamerasOfCamerasJsonAndColmap) {
  ExportScene(scene_, images_, Out());
  const nlohmann::json t = nlohmann::json::parse(ReadFile(Out() + "/transforms.json"));
  const nlohmann::json cj = nlohmann::json::parse(ReadFile(Out() + "/cameras.json"));
  const auto cams = DataLines(ReadFile(Out() + "/sparse/0/cameras.txt"));
  const auto ims = DataLines(ReadFile(Out() + "/sparse/0/images.txt"));
  EXPECT_EQ(t["camera_model"], "OPENCV");
  EXPECT_EQ(t["ply_file_path"], "scene.ply");
  EXPECT_EQ(t["k1"].get<double>(), 0.0);
  ASSERT_EQ(t["frames"].size(), static_cast<size_t>(kN));
  EXPECT_TRUE(t.contains("fl_x"));  // one focal for every view here: a top-level key
  for (int i = 0; i < kN; ++i) {
    const nlohmann::json& f = t["frames"][i];
    const nlohmann::json& c = cj["images"][i];
    const std::string path = f["file_path"].get<std::string>();
    EXPECT_EQ(path, "nerfstudio_images/00" + std::to_string(i) + ".png");
    cv::Mat bgr = cv::imread(Out() + "/" + path, cv::IMREAD_COLOR), rgb;
    ASSERT_FALSE(bgr.empty()) << path;
    EXPECT_EQ(bgr.cols, Ns(t, f, "w"));
    EXPECT_EQ(bgr.rows, Ns(t, f, "h"));
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    EXPECT_TRUE(torch::from_blob(rgb.data, {kH, kW, 3}, torch::kUInt8).equal(images_[i].rgb));
    // cameras.json: K at the network size, cam_to_world in OpenCV axes.
    EXPECT_NEAR(Ns(t, f, "fl_x"), c["K"][0][0].get<double>(), 1e-9);
    EXPECT_NEAR(Ns(t, f, "fl_y"), c["K"][1][1].get<double>(), 1e-9);
    EXPECT_NEAR(Ns(t, f, "cx"), c["K"][0][2].get<double>() + 0.5, 1e-9);
    EXPECT_NEAR(Ns(t, f, "cy"), c["K"][1][2].get<double>() + 0.5, 1e-9);
    const at::Tensor gl = Mat4Of(f["transform_matrix"]);
    const at::Tensor flip = torch::diag(torch::tensor({1.0, -1.0, -1.0, 1.0}, torch::kFloat64));
    const at::Tensor cv_c2w = gl.matmul(flip);
    EXPECT_LT((cv_c2w - Mat4Of(c["cam_to_world"])).abs().max().item<double>(), 1e-9);
    // COLMAP: the same camera at the original size (x_original = (x + crop) / scale) ...
    std::istringstream cam(cams[i]);
    int id, w, h;
    std::string model;
    double fx, fy, cx, cy;
    cam >> id >> model >> w >> h >> fx >> fy >> cx >> cy;
    const image::Image& im = images_[i];
    EXPECT_NEAR(Ns(t, f, "fl_x"), fx * im.scale_x, 1e-6);
    EXPECT_NEAR(Ns(t, f, "cx"), cx * im.scale_x - im.crop_x, 1e-6);
    EXPECT_NEAR(Ns(t, f, "cy"), cy * im.scale_y - im.crop_y, 1e-6);
    // ... and its world-to-camera pose is the inverse of the OpenCV-axes transform_matrix.
    std::istringstream line(ims[2 * i]);
    int image_id;
    double qw, qx, qy, qz, tx, ty, tz;
    line >> image_id >> qw >> qx >> qy >> qz >> tx >> ty >> tz;
    EXPECT_EQ(f["colmap_im_id"], image_id);
    const at::Tensor w2c = cv_c2w.inverse();
    const at::Tensor r = align::QuatToRotmat(torch::tensor({qx, qy, qz, qw}, torch::kFloat64));
    EXPECT_LT((r - w2c.narrow(0, 0, 3).narrow(1, 0, 3)).abs().max().item<double>(), 1e-6);
    EXPECT_LT((torch::tensor({tx, ty, tz}, torch::kFloat64) - w2c.narrow(0, 0, 3).select(1, 3))
                  .abs()
                  .max()
                  .item<double>(),
              1e-6);
    // nerfstudio's projection: camera looks down -z, image y is up; pixel (row, col) has its
    // centre at (col + 0.5, row + 0.5).
    const int row = 17, col = 40;
    const at::Tensor x = scene_.pts3d[i][row][col].to(torch::kFloat64);
    const at::Tensor p = gl.inverse().matmul(torch::cat({x, torch::ones({1}, torch::kFloat64)}));
    const double z = -p[2].item<double>();
    ASSERT_GT(z, 0);
    EXPECT_NEAR(Ns(t, f, "fl_x") * p[0].item<double>() / z + Ns(t, f, "cx"), col + 0.5, 1e-3);
    EXPECT_NEAR(Ns(t, f, "fl_y") * -p[1].item<double>() / z + Ns(t, f, "cy"), row + 0.5, 1e-3);
  }
}

// Focals that differ between views are per-frame keys; the shared image size stays on top.
TEST_F(Export, TransformsJsonPerFrameIntrinsicsWhenTheyDiffer) {
  scene_.focals = torch::tensor({50.0, 60.0, 70.0});
  ExportScene(scene_, images_, Out());
  const nlohmann::json t = nlohmann::json::parse(ReadFile(Out() + "/transforms.json"));
  EXPECT_FALSE(t.contains("fl_x"));
  EXPECT_EQ(t["w"], kW);
  EXPECT_EQ(t["h"], kH);
  for (int i = 0; i < kN; ++i) {
    EXPECT_EQ(t["frames"][i]["fl_x"].get<double>(), 50.0 + 10 * i);
    EXPECT_FALSE(t["frames"][i].contains("w"));
  }
}

// Inputs at the network size are named where they are (relative to the output folder) and not
// copied; views without pixels name their original file with the cameras at its size.
TEST_F(Export, TransformsJsonNamesInputsThatWereNotResized) {
  fs::create_directories(dir_ + "/photos");
  for (int i = 0; i < kN; ++i) {
    image::Image& im = images_[i];
    im.original_width = kW;
    im.original_height = kH;
    im.scale_x = im.scale_y = 1;
    im.crop_y = 0;
    im.path = dir_ + "/photos/v" + std::to_string(i) + ".png";
    ASSERT_TRUE(cv::imwrite(im.path, cv::Mat(kH, kW, CV_8UC3, cv::Scalar(1, 2, 3))));
  }
  images_[2].path = dir_ + "/photos/missing.png";  // no file: its pixels are written
  ExportScene(scene_, images_, Out());
  const nlohmann::json t = nlohmann::json::parse(ReadFile(Out() + "/transforms.json"));
  EXPECT_EQ(t["frames"][0]["file_path"], "../photos/v0.png");
  EXPECT_EQ(t["frames"][1]["file_path"], "../photos/v1.png");
  EXPECT_EQ(t["frames"][2]["file_path"], "nerfstudio_images/002.png");
  EXPECT_FALSE(fs::exists(Out() + "/nerfstudio_images/000.png"));
  EXPECT_NEAR(t["cx"].get<double>(), kW / 2.0 + 0.5, 1e-9);
}

// Views without pixels (align from pairs without images) name their original file, with the
// cameras at its size (COLMAP's); a view with neither pixels nor a file is left out.
TEST_F(Export, TransformsJsonWithoutPixelsNamesTheOriginals) {
  for (auto& im : images_) im.rgb = at::Tensor();
  images_[1].path.clear();  // neither pixels nor a file: left out
  ExportScene(scene_, images_, Out());
  const nlohmann::json t = nlohmann::json::parse(ReadFile(Out() + "/transforms.json"));
  ASSERT_EQ(t["frames"].size(), 2u);
  EXPECT_EQ(t["frames"][0]["file_path"], RelativeForTest("/photos/view0.jpg", Out()));
  EXPECT_EQ(t["w"], 128);
  EXPECT_NEAR(t["fl_x"].get<double>(), focal_ / 0.5, 1e-4);
  EXPECT_NEAR(t["cy"].get<double>(), (kH / 2.0 + 0.5 + 1) / 0.5, 1e-6);  // COLMAP's cy
  EXPECT_FALSE(fs::exists(Out() + "/nerfstudio_images"));
}

TEST_F(Export, ImagesWithoutPixelsAreGrey) {
  for (auto& im : images_) {
    im.rgb = at::Tensor();
    im.path.clear();
  }
  ExportOptions opt;
  opt.glb = opt.maps = false;
  ExportScene(scene_, images_, Out(), opt);
  EXPECT_FALSE(fs::exists(Out() + "/scene.glb"));
  const auto ims = DataLines(ReadFile(Out() + "/sparse/0/images.txt"));
  EXPECT_NE(ims[0].find("image_000.png"), std::string::npos);
  const auto a = ReadNpz(Out() + "/scene.npz", dir_);
  EXPECT_EQ(a.count("rgb_0"), 0u);
}

// --mesh: the TSDF of exact depth maps lies on the synthetic wall z = 4 + 0.2 sin(1.5 x) cos(1.5 y)
// (world frame), to a fraction of the voxel; mesh.glb holds the same triangles; the page embeds
// the mesh for its toggle.
TEST_F(Export, MeshLiesOnTheSurfaceOfTheDepthMaps) {
  for (auto& m : scene_.masks) m.fill_(true);
  ExportOptions options;
  options.mesh = true;
  const ExportSummary s = ExportScene(scene_, images_, Out(), options);
  ASSERT_GT(s.mesh_triangles, 100u);
  // Automatic voxel: twice a pixel's footprint at the median depth (about 4 / focal).
  EXPECT_NEAR(s.mesh_voxel, 2 * 4.0 / focal_, 0.2 * 2 * 4.0 / focal_);
  EXPECT_EQ(s.files.size(), 9u + 6u * kN + 2u);
  const io::PointCloud ply = io::ReadPly(Out() + "/mesh.ply");  // the vertices
  ASSERT_EQ(ply.size(), s.mesh_vertices);
  EXPECT_EQ(ply.normals.size(), 3 * ply.size());
  EXPECT_EQ(ply.rgb.size(), 3 * ply.size());
  std::vector<double> error;
  for (size_t k = 0; k < ply.size(); ++k) {
    const double x = ply.xyz[3 * k], y = ply.xyz[3 * k + 1], z = ply.xyz[3 * k + 2];
    error.push_back(std::abs(z - (4 + 0.2 * std::sin(1.5 * x) * std::cos(1.5 * y))));
  }
  std::sort(error.begin(), error.end());
  EXPECT_LT(error[error.size() / 2], 0.1 * s.mesh_voxel);
  EXPECT_LT(error.back(), 0.5 * s.mesh_voxel);

  tinygltf::Model model;
  ASSERT_NO_FATAL_FAILURE(LoadGlb(Out() + "/mesh.glb", &model));
  ASSERT_EQ(model.meshes.size(), 1u);
  const auto& prim = model.meshes[0].primitives[0];
  EXPECT_EQ(prim.mode, TINYGLTF_MODE_TRIANGLES);
  EXPECT_EQ(model.accessors[prim.indices].count, 3 * s.mesh_triangles);
  EXPECT_EQ(model.accessors[prim.attributes.at("POSITION")].count, s.mesh_vertices);
  EXPECT_NE(ReadFile(Out() + "/viewer.html").find("\"triangles\""), std::string::npos);
}

TEST_F(Export, MeshOnlyWhenAskedAndItsVoxelChecked) {
  ExportScene(scene_, images_, Out());
  EXPECT_FALSE(fs::exists(Out() + "/mesh.ply"));
  EXPECT_EQ(ReadFile(Out() + "/viewer.html").find("\"triangles\""), std::string::npos);
  ExportOptions options;
  options.mesh = true;
  options.overwrite = true;
  options.mesh_voxel = 100;  // larger than the scene
  try {
    ExportScene(scene_, images_, dir_ + "/big", options);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--mesh-voxel 100 is too large"), std::string::npos)
        << e.what();
  }
  options.mesh_voxel = 1e-6;  // millions of voxels across
  EXPECT_THROW(ExportScene(scene_, images_, dir_ + "/small", options), Error);
  options.mesh_voxel = 0;
  for (auto& m : scene_.masks) m.fill_(false);  // nothing confident
  try {
    ExportScene(scene_, images_, dir_ + "/empty", options);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no point is above the confidence threshold"),
              std::string::npos)
        << e.what();
  }
  for (const char* d : {"/big", "/small", "/empty"}) EXPECT_FALSE(fs::exists(dir_ + d)) << d;
}

TEST(Intrinsics, OriginalAndQuaternionConventions) {
  image::Image im;
  im.scale_x = 0.25;
  im.scale_y = 0.5;
  im.crop_x = 4;
  im.crop_y = 2;
  Intrinsics k;
  k.fx = k.fy = 100;
  k.cx = 32;
  k.cy = 24;
  const Intrinsics o = ToOriginal(k, im);
  EXPECT_DOUBLE_EQ(o.fx, 400);
  EXPECT_DOUBLE_EQ(o.fy, 200);
  EXPECT_DOUBLE_EQ(o.cx, (32 + 0.5 + 4) / 0.25 - 0.5);
  EXPECT_DOUBLE_EQ(o.cy, (24 + 0.5 + 2) / 0.5 - 0.5);
  // 90 degrees about z.
  const at::Tensor r =
      torch::tensor({0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0}).reshape({3, 3});
  const auto q = RotationToQuaternionWxyz(r);
  EXPECT_NEAR(q[0], std::sqrt(0.5), 1e-7);
  EXPECT_NEAR(q[3], std::sqrt(0.5), 1e-7);
  EXPECT_NEAR(q[1], 0, 1e-7);
}

}  // namespace
}  // namespace test3r::exporter
