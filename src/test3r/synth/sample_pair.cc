#include "test3r/synth/sample_pair.h"

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r::synth {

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

}  // namespace

std::vector<std::string> WriteSamplePair(const std::string& out) {
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec || !fs::is_directory(out)) Fail("cannot create output directory ", out);
  const cv::Mat base = Texture(800, 600);
  const std::vector<cv::Point2f> src{{0, 0}, {799, 0}, {799, 599}, {0, 599}};
  const std::vector<cv::Point2f> dst{{40, 20}, {760, 60}, {780, 560}, {10, 590}};
  cv::Mat warped;
  std::vector<std::string> paths;
  cv::warpPerspective(base, warped, cv::getPerspectiveTransform(src, dst), base.size(),
                      cv::INTER_LINEAR, cv::BORDER_REFLECT);
  for (const auto& [name, img] :
       {std::pair<std::string, cv::Mat>{"view1.png", base}, {"view2.png", warped}}) {
    const std::string path = (fs::path(out) / name).string();
    std::vector<uchar> png;
    if (!cv::imencode(".png", img, png)) Fail("cannot encode ", path);
    WriteFileAtomic(path, std::string(png.begin(), png.end()));
    paths.push_back(path);
  }
  return paths;
}

}  // namespace test3r::synth
