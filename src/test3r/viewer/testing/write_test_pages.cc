// Writes the pages that viewer/test/browser.test.mjs opens in headless Chromium, made through the
// same path as a real reconstruction (align::Scene + images -> MakeViewerScene -> the page), and
// expected.json with the counts the pages must report.
// Usage: test3r_viewer_test_pages OUT_DIR [WIDTH HEIGHT] (views of 128x96 unless given; a larger
// size makes pages over the 500k-point cap, to time by hand)

#include <torch/torch.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"
#include "test3r/viewer/scene_adapter.h"
#include "test3r/viewer/viewer.h"

namespace {

using test3r::viewer::ViewerScene;
using Vec = std::array<double, 3>;

constexpr int kViews = 3;
constexpr double kThreshold = 3;

Vec Sub(Vec a, Vec b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec Cross(Vec a, Vec b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double Dot(Vec a, Vec b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec Normalize(Vec a) {
  const double n = std::sqrt(Dot(a, a));
  return {a[0] / n, a[1] / n, a[2] / n};
}

// A small room (y points down, as in DUSt3R's camera-0 frame): floor, three walls and a ball, with
// checker textures; returns the depth along the ray and the colour.
struct Hit {
  double t = 1e30;
  std::array<uint8_t, 3> rgb{0, 0, 0};
};

Hit CastRay(Vec origin, Vec dir) {
  Hit best;
  auto checker = [](double a, double b, std::array<uint8_t, 3> light, std::array<uint8_t, 3> dark) {
    return (static_cast<int>(std::floor(a * 2)) + static_cast<int>(std::floor(b * 2))) % 2 == 0
               ? light
               : dark;
  };
  auto plane = [&](int axis, double at, auto colour) {
    if (std::abs(dir[axis]) < 1e-9) return;
    const double t = (at - origin[axis]) / dir[axis];
    if (t <= 0 || t >= best.t) return;
    const Vec p = {origin[0] + t * dir[0], origin[1] + t * dir[1], origin[2] + t * dir[2]};
    best.t = t;
    best.rgb = colour(p);
  };
  plane(1, 1.2, [&](Vec p) {
    return checker(p[0], p[2], {210, 190, 150}, {120, 95, 70});
  });  // floor
  plane(2, 7.0, [&](Vec p) { return checker(p[0], p[1], {90, 140, 200}, {40, 70, 130}); });  // back
  plane(0, -3.0, [&](Vec p) { return checker(p[2], p[1], {200, 90, 80}, {120, 40, 40}); });  // left
  plane(0, 3.0, [&](Vec p) {
    return checker(p[2], p[1], {90, 190, 110}, {40, 110, 60});
  });                                                                          // right
  plane(1, -2.0, [&](Vec) { return std::array<uint8_t, 3>{225, 225, 225}; });  // ceiling
  const Vec centre = {0.2, 0.45, 4.2};
  const double radius = 0.75;
  const Vec oc = Sub(origin, centre);
  const double b = Dot(oc, dir), c = Dot(oc, oc) - radius * radius, disc = b * b - c;
  if (disc > 0) {
    const double t = -b - std::sqrt(disc);
    if (t > 0 && t < best.t) {
      best.t = t;
      const Vec p = {origin[0] + t * dir[0], origin[1] + t * dir[1], origin[2] + t * dir[2]};
      const double shade = 0.55 + 0.45 * std::max(0.0, -Normalize(Sub(p, centre))[1]);
      best.rgb = {static_cast<uint8_t>(250 * shade), static_cast<uint8_t>(200 * shade),
                  static_cast<uint8_t>(40 * shade)};
    }
  }
  return best;
}

// Deterministic confidences spread over [1, 10).
float Confidence(int view, int pixel) {
  uint32_t h = static_cast<uint32_t>(view * 1000003 + pixel) * 2654435761u;
  h ^= h >> 15;
  h *= 2246822519u;
  h ^= h >> 13;
  return 1.0f + 9.0f * static_cast<float>(h % 10000) / 10000.0f;
}

struct Synthetic {
  test3r::align::Scene scene;
  std::vector<test3r::image::Image> images;
};

Synthetic MakeSynthetic(int width, int height) {
  Synthetic s;
  const double f = 0.9 * width;
  const double cx = width / 2.0, cy = height / 2.0;
  const Vec target = {0.2, 0.3, 4.2};
  at::Tensor poses = torch::zeros({kViews, 4, 4}, torch::kFloat32);
  for (int i = 0; i < kViews; ++i) {
    const Vec centre = {-0.9 + 0.9 * i, -0.25 * (i % 2), 0.15 * i};
    const Vec z = Normalize(Sub(target, centre));
    const Vec x = Normalize(Cross({0, 1, 0}, z));
    const Vec y = Cross(z, x);
    for (int r = 0; r < 3; ++r) {
      poses[i][r][0] = x[r];
      poses[i][r][1] = y[r];
      poses[i][r][2] = z[r];
      poses[i][r][3] = centre[r];
    }
    poses[i][3][3] = 1;
    at::Tensor pts = torch::zeros({height, width, 3}, torch::kFloat32);
    at::Tensor conf = torch::zeros({height, width}, torch::kFloat32);
    at::Tensor rgb = torch::zeros({height, width, 3}, torch::kUInt8);
    auto p = pts.accessor<float, 3>();
    auto c = conf.accessor<float, 2>();
    auto colour = rgb.accessor<uint8_t, 3>();
    for (int v = 0; v < height; ++v) {
      for (int u = 0; u < width; ++u) {
        const double a = (u - cx) / f, b = (v - cy) / f;
        const Vec dir = Normalize(
            {a * x[0] + b * y[0] + z[0], a * x[1] + b * y[1] + z[1], a * x[2] + b * y[2] + z[2]});
        const Hit hit = CastRay(centre, dir);
        for (int k = 0; k < 3; ++k) {
          p[v][u][k] = static_cast<float>(centre[k] + hit.t * dir[k]);
          colour[v][u][k] = hit.rgb[k];
        }
        c[v][u] = Confidence(i, v * width + u);
      }
    }
    s.scene.pts3d.push_back(pts);
    s.scene.conf.push_back(conf);
    s.scene.masks.push_back(conf > kThreshold);
    s.scene.depthmaps.push_back(torch::zeros({height, width}));
    test3r::image::Image im;
    im.rgb = rgb;
    im.height = height;
    im.width = width;
    im.path = "synthetic/view_" + std::to_string(i) + ".png";
    s.images.push_back(im);
  }
  s.scene.poses_c2w = poses;
  s.scene.focals = torch::full({kViews}, f, torch::kFloat32);
  s.scene.principal_points = torch::tensor({cx, cy}, torch::kFloat32).repeat({kViews, 1});
  s.scene.final_loss = 0.0123;
  return s;
}

nlohmann::json RunInfo(const char* method, int width, int height) {
  return {{"images", kViews},
          {"size", std::to_string(width) + "x" + std::to_string(height)},
          {"method", method},
          {"alignment", {{"loss", 0.0123}, {"iterations", 300}}},
          {"seconds", {{"inference", 1.5}, {"alignment", 2.25}}},
          {"test3r", {{"lr", 1e-5}, {"epochs", 1}, {"prompt_length", 32}}}};
}

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc != 2 && argc != 4)
      test3r::Fail("usage: test3r_viewer_test_pages OUT_DIR [WIDTH HEIGHT]");
    const int width = argc == 4 ? std::atoi(argv[2]) : 128;
    const int height = argc == 4 ? std::atoi(argv[3]) : 96;
    if (width < 8 || height < 8)
      test3r::Fail("views must be at least 8x8, not ", width, "x", height);
    const std::filesystem::path out = argv[1];
    std::filesystem::create_directories(out);
    Synthetic synthetic = MakeSynthetic(width, height);
    test3r::viewer::ViewerOptions options;
    options.conf_threshold = kThreshold;
    options.title = "test3r viewer: synthetic room";

    const ViewerScene sample = test3r::viewer::MakeViewerScene(synthetic.scene, synthetic.images,
                                                               RunInfo("DUSt3R", width, height));
    const auto start = std::chrono::steady_clock::now();
    test3r::viewer::WriteViewerHtml((out / "sample.html").string(), sample, options);
    std::cout << "sample.html: " << sample.num_points() << " points, written in "
              << std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()
              << " s\n";

    ViewerScene zero = sample;
    for (float& c : zero.confidence) c = std::min(c, static_cast<float>(kThreshold));
    test3r::viewer::WriteViewerHtml((out / "zero.html").string(), zero, options);

    ViewerScene empty;
    empty.cameras = {sample.cameras[0]};
    test3r::viewer::WriteViewerHtml((out / "empty.html").string(), empty, options);

    test3r::viewer::ViewerOptions capped = options;
    capped.max_points = 5000;
    test3r::viewer::WriteViewerHtml((out / "subsampled.html").string(), sample, capped);

    // The sample with a mesh: view 0's pixel grid, two triangles per 2x2 cell, its colours.
    ViewerScene meshed = sample;
    {
      const at::Tensor pts = synthetic.scene.pts3d[0].contiguous();
      const at::Tensor rgb = synthetic.images[0].rgb.contiguous();
      const int h = static_cast<int>(pts.size(0)), w = static_cast<int>(pts.size(1));
      test3r::viewer::ViewerMesh mesh;
      mesh.xyz.assign(pts.data_ptr<float>(), pts.data_ptr<float>() + pts.numel());
      mesh.rgb.assign(rgb.data_ptr<uint8_t>(), rgb.data_ptr<uint8_t>() + rgb.numel());
      for (int r = 0; r + 1 < h; ++r)
        for (int c = 0; c + 1 < w; ++c) {
          const uint32_t a = r * w + c, b = a + 1, d = a + w, e = d + 1;
          mesh.triangles.insert(mesh.triangles.end(), {a, d, b, b, d, e});
        }
      meshed.mesh = std::move(mesh);
    }
    test3r::viewer::WriteViewerHtml((out / "mesh.html").string(), meshed, options);

    // Three "methods": the sample, and two copies with their points displaced differently.
    ViewerScene noisy = sample, shifted = sample;
    for (size_t i = 0; i < noisy.xyz.size(); ++i) {
      noisy.xyz[i] += 0.08f * std::sin(static_cast<float>(i) * 12.9898f);
      shifted.xyz[i] += i % 3 == 2 ? 0.3f : 0.0f;
    }
    for (size_t i = 0; i < shifted.confidence.size(); ++i) shifted.confidence[i] *= 0.8f;
    test3r::viewer::PointCloud truth;
    truth.xyz = sample.xyz;
    test3r::viewer::ComparisonPage comparison;
    comparison.scenes = {
        {"DUSt3R", &noisy}, {"DUSt3R + Test3R", &shifted}, {"DUSt3R + Test3R-S", &sample}};
    comparison.metrics.columns = {"method", "Acc", "Comp", "NC"};
    comparison.metrics.rows = {{std::string("DUSt3R"), 0.8493, 1.0825, 0.4486},
                               {std::string("DUSt3R + Test3R"), 1.6634, 0.4958, 0.4305},
                               {std::string("DUSt3R + Test3R-S"), 0.1091, 0.5512, 0.4438}};
    comparison.ground_truth = truth;
    test3r::viewer::ViewerOptions comparison_options = options;
    comparison_options.title = "test3r demo: synthetic room";
    test3r::viewer::WriteComparisonHtml((out / "comparison.html").string(), comparison,
                                        comparison_options);

    const nlohmann::json expected = {
        {"threshold", kThreshold},
        {"cameras", kViews},
        {"points", sample.num_points()},
        {"pointsAbove", test3r::viewer::PointsAbove(sample, kThreshold)},
        {"maskedPoints",
         [&] {
           int64_t n = 0;
           for (const auto& m : synthetic.scene.masks) n += m.sum().item<int64_t>();
           return n;
         }()},
        {"subsampledPoints", capped.max_points},
        {"meshTriangles", meshed.mesh->triangles.size() / 3},
        {"comparisonPointsAbove",
         {test3r::viewer::PointsAbove(noisy, kThreshold),
          test3r::viewer::PointsAbove(shifted, kThreshold),
          test3r::viewer::PointsAbove(sample, kThreshold)}}};
    test3r::WriteFileAtomic((out / "expected.json").string(), expected.dump(2) + "\n");
    std::cout << "wrote sample.html, zero.html, empty.html, subsampled.html, comparison.html and "
                 "expected.json to "
              << out.string() << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
}
