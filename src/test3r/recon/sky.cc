#include "test3r/recon/sky.h"

#include <torch/torch.h>

#include <algorithm>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "test3r/util/error.h"

namespace test3r::recon {

at::Tensor SegmentSky(const at::Tensor& rgb) {
  if (rgb.dim() != 3 || rgb.size(2) != 3 || rgb.scalar_type() != torch::kUInt8)
    Fail("sky segmentation: expected an [H, W, 3] uint8 image, got ", rgb.sizes(), " ",
         rgb.scalar_type());
  const int h = static_cast<int>(rgb.size(0)), w = static_cast<int>(rgb.size(1));
  // Upstream segments scene.imgs = rgb(normalised tensor): float32 (v/255 - 0.5)/0.5 * 0.5 + 0.5,
  // then np.uint8(255 * x), which truncates (some values come back one lower).
  at::Tensor x = rgb.cpu().to(torch::kFloat32).div(255).sub(0.5).div(0.5);
  x = x.mul(0.5).add(0.5).clamp(0, 1).mul(255).to(torch::kUInt8).contiguous();
  cv::Mat img(h, w, CV_8UC3, x.data_ptr<uint8_t>());
  cv::Mat hsv;
  cv::cvtColor(img, hsv, cv::COLOR_BGR2HSV);

  cv::Mat mask;
  cv::inRange(hsv, cv::Scalar(0, 0, 100), cv::Scalar(30, 255, 255), mask);
  for (int r = 0; r < h; ++r) {
    const cv::Vec3b* p = hsv.ptr<cv::Vec3b>(r);
    uint8_t* m = mask.ptr<uint8_t>(r);
    for (int c = 0; c < w; ++c) {
      const int s = p[c][1], v = p[c][2];
      if ((s < 10 && v > 150) || (s < 30 && v > 180) || (s < 50 && v > 220)) m[c] = 255;
    }
  }
  // scipy.ndimage.binary_opening: erosion then dilation, both with a zero border.
  const cv::Mat kernel = cv::Mat::ones(5, 5, CV_8U);
  cv::Mat eroded, opened;
  cv::erode(mask, eroded, kernel, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::dilate(eroded, opened, kernel, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));

  cv::Mat labels, stats, centroids;
  const int count = cv::connectedComponentsWithStats(opened, labels, stats, centroids, 8, CV_32S);
  std::vector<int> sizes;
  for (int k = 1; k < count; ++k) sizes.push_back(stats.at<int>(k, cv::CC_STAT_AREA));
  std::vector<int> order(sizes.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return sizes[a] > sizes[b]; });
  std::vector<bool> keep(count, false);
  for (int k : order) {
    if (!(sizes[k] > sizes[order[0]] / 2.0)) break;
    keep[k + 1] = true;
  }
  at::Tensor out = torch::zeros({h, w}, torch::kBool);
  bool* o = out.data_ptr<bool>();
  for (int r = 0; r < h; ++r) {
    const int* l = labels.ptr<int>(r);
    for (int c = 0; c < w; ++c) o[r * w + c] = keep[l[c]];
  }
  return out;
}

}  // namespace test3r::recon
