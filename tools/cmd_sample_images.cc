#include <filesystem>
#include <iostream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "commands.h"
#include "test3r/util/error.h"

namespace fs = std::filesystem;

namespace test3r::cli {

namespace {

// A textured planar scene seen from two viewpoints (a homography apart): enough for a smoke run
// of `infer` on a fresh clone without any dataset.
cv::Mat Texture(int w, int h) {
  cv::Mat img(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const bool check = ((x / 40) + (y / 40)) % 2 == 0;
      img.at<cv::Vec3b>(y, x) =
          cv::Vec3b(static_cast<uint8_t>(check ? 200 : 60 + 150 * x / w),
                    static_cast<uint8_t>(80 + 120 * y / h), static_cast<uint8_t>(check ? 50 : 220));
    }
  }
  for (int i = 0; i < 12; ++i) {
    cv::circle(img, {(i * 97) % w, (i * 61) % h}, 15 + (i * 7) % 30,
               cv::Scalar(30 * i % 255, 255 - 20 * i, 90), -1);
  }
  return img;
}

void RunSampleImages(const std::string& out) {
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec || !fs::is_directory(out)) Fail("cannot create output directory ", out);
  const cv::Mat base = Texture(800, 600);
  const std::vector<cv::Point2f> src{{0, 0}, {799, 0}, {799, 599}, {0, 599}};
  const std::vector<cv::Point2f> dst{{40, 20}, {760, 60}, {780, 560}, {10, 590}};
  cv::Mat warped;
  cv::warpPerspective(base, warped, cv::getPerspectiveTransform(src, dst), base.size(),
                      cv::INTER_LINEAR, cv::BORDER_REFLECT);
  for (const auto& [name, img] :
       {std::pair<std::string, cv::Mat>{"view1.png", base}, {"view2.png", warped}}) {
    const std::string path = (fs::path(out) / name).string();
    const std::string tmp = (fs::path(out) / ("." + name + ".tmp.png")).string();
    if (!cv::imwrite(tmp, img)) Fail("cannot write ", path);
    fs::rename(tmp, path, ec);
    if (ec) Fail("cannot write ", path, ": ", ec.message());
    std::cout << path << "\n";
  }
}

}  // namespace

void RegisterSampleImages(CLI::App& app) {
  auto out = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand(
      "sample-images", "write two sample photos of a textured plane (for a smoke run)");
  cmd->add_option("--out", *out, "output directory")->required();
  cmd->callback([out] { RunSampleImages(*out); });
}

}  // namespace test3r::cli
