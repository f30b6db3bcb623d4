#include "test3r/image/image.h"

#include <fcntl.h>
#include <torch/torch.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "test3r/image/image_header.h"
#include "test3r/image/resample.h"
#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace fs = std::filesystem;

namespace test3r::image {
namespace {

// Python's round(): exact halves go to the even neighbour (round(0.5) == 0, round(1.5) == 2).
double RoundHalfEven(double v) {
  const double nearest = std::round(v);  // halves away from zero
  if (std::abs(nearest - v) == 0.5) return 2.0 * std::round(v / 2.0);
  return nearest;
}

// Upstream _resize_pil_image: the long side becomes long_edge, the other one
// int(round(x * long_edge / S)); LANCZOS when shrinking, BICUBIC otherwise (also when the size
// does not change, where Pillow returns a copy).
cv::Mat ResizeLongEdge(const cv::Mat& rgb, int long_edge, const std::string& what) {
  const int longest = std::max(rgb.cols, rgb.rows);
  const ResampleFilter filter =
      longest > long_edge ? ResampleFilter::kLanczos : ResampleFilter::kBicubic;
  // Python computes x * long_edge exactly (integers), then one true division.
  auto scaled = [&](int x) {
    return static_cast<int>(
        RoundHalfEven(static_cast<double>(static_cast<int64_t>(x) * long_edge) / longest));
  };
  const int width = scaled(rgb.cols);
  const int height = scaled(rgb.rows);
  if (width <= 0 || height <= 0) {
    Fail("cannot preprocess ", what, " (", rgb.cols, "x", rgb.rows, "): resizing to long side ",
         long_edge, " leaves an empty image");
  }
  return ResizePil(rgb, width, height, filter);
}

// Upstream load_images' square-crop mode (model::InputSize::kSquareCropSize).
constexpr int kSquareCropSize = 224;
// The largest resized image before the crop (4096 x 4096; the long-side modes stay under 2048^2).
constexpr double kMaxResizedPixels = 4096.0 * 4096.0;

Image Preprocess(const cv::Mat& rgb, int size, bool square_ok, int patch_size,
                 const std::string& what) {
  if (size <= 0) Fail("cannot preprocess ", what, ": invalid size ", size, " (must be > 0)");
  if (patch_size <= 0) {
    Fail("cannot preprocess ", what, ": invalid patch size ", patch_size, " (must be > 0)");
  }
  if (rgb.empty() || rgb.type() != CV_8UC3) {
    Fail("cannot preprocess ", what, ": expected non-empty 8-bit RGB pixels (CV_8UC3), got ",
         rgb.cols, "x", rgb.rows, " of OpenCV type ", rgb.type());
  }
  const int width1 = rgb.cols;
  const int height1 = rgb.rows;
  // An image that fits inside one patch (a 1x1 PNG) holds less than one token's pixels: upsampled
  // to the network input it gave a scene of 0 points with exit 0.
  if (width1 < patch_size && height1 < patch_size) {
    Fail("cannot preprocess ", what, " (", width1, "x", height1, "): smaller than one ", patch_size,
         "x", patch_size, " patch of the network");
  }

  cv::Mat resized;
  if (size == kSquareCropSize) {
    // The short side becomes 224: long side round(224 * max(W/H, H/W)).
    const double aspect =
        std::max(static_cast<double>(width1) / height1, static_cast<double>(height1) / width1);
    // A thin strip (a 321-byte 1x60000 PNG) would need a 224 x 13.4M intermediate: refused
    // before allocating, like every size the tool accepts.
    if (size * size * aspect > kMaxResizedPixels) {
      Fail("cannot preprocess ", what, " (", width1, "x", height1, "): its aspect ratio needs a ",
           size, "x", static_cast<int64_t>(RoundHalfEven(size * aspect)),
           " intermediate for the square crop (at most ", kMaxResizedPixels, " pixels)");
    }
    resized = ResizeLongEdge(rgb, static_cast<int>(RoundHalfEven(size * aspect)), what);
  } else {
    resized = ResizeLongEdge(rgb, size, what);
  }

  const int width = resized.cols;
  const int height = resized.rows;
  const int cx = width / 2;
  const int cy = height / 2;
  double half_w;
  double half_h;
  if (size == kSquareCropSize) {
    half_w = half_h = std::min(cx, cy);
  } else {
    // Upstream computes these in Python floats: ((2 * cx) // p) * p / 2.
    half_w = static_cast<double>((2 * cx) / patch_size * patch_size) / 2;
    half_h = static_cast<double>((2 * cy) / patch_size * patch_size) / 2;
    if (!square_ok && width == height) half_h = 3 * half_w / 4;
  }
  // PIL's crop rounds every box coordinate with Python's round().
  const int x0 = static_cast<int>(RoundHalfEven(cx - half_w));
  const int y0 = static_cast<int>(RoundHalfEven(cy - half_h));
  const int x1 = static_cast<int>(RoundHalfEven(cx + half_w));
  const int y1 = static_cast<int>(RoundHalfEven(cy + half_h));
  if (x1 <= x0 || y1 <= y0) {
    Fail("cannot preprocess ", what, " (", width1, "x", height1, "): resized to ", width, "x",
         height, ", the centre crop for size ", size, " and patch size ", patch_size, " is empty");
  }
  const cv::Mat cropped = resized(cv::Rect(x0, y0, x1 - x0, y1 - y0)).clone();

  Image out;
  out.height = cropped.rows;
  out.width = cropped.cols;
  out.original_height = height1;
  out.original_width = width1;
  out.scale_x = static_cast<double>(width) / width1;
  out.scale_y = static_cast<double>(height) / height1;
  out.crop_x = x0;
  out.crop_y = y0;
  out.rgb = torch::from_blob(cropped.data, {out.height, out.width, 3}, torch::kUInt8).clone();
  // torchvision ToTensor (float32 division by 255) then Normalize(0.5, 0.5), in that order, so
  // the float32 values are bit-identical to upstream's.
  out.tensor = out.rgb.permute({2, 0, 1})
                   .unsqueeze(0)
                   .to(torch::kFloat32)
                   .div(255)
                   .sub(0.5)
                   .div(0.5)
                   .contiguous();
  return out;
}

// libpng and libjpeg print their own complaints about a corrupt file on stderr; the Error thrown
// for it says it once.
class QuietStderr {
 public:
  QuietStderr() : lock_(Mutex()) {
    std::fflush(stderr);
    saved_ = ::dup(STDERR_FILENO);
    const int null = ::open("/dev/null", O_WRONLY);
    if (saved_ >= 0 && null >= 0) ::dup2(null, STDERR_FILENO);
    if (null >= 0) ::close(null);
  }
  ~QuietStderr() {
    std::fflush(stderr);
    if (saved_ >= 0) ::dup2(saved_, STDERR_FILENO), ::close(saved_);
  }
  QuietStderr(const QuietStderr&) = delete;
  QuietStderr& operator=(const QuietStderr&) = delete;

 private:
  static std::mutex& Mutex() {
    static std::mutex m;
    return m;
  }
  std::lock_guard<std::mutex> lock_;
  int saved_ = -1;
};

}  // namespace

cv::Mat ReadRgb(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) Fail("cannot read image ", path, ": is a directory");
  if (!std::ifstream(path, std::ios::binary)) {
    Fail("cannot read image ", path, ": ", std::strerror(errno));
  }
  {
    const MappedFile file(path);
    const auto dims = ReadImageDims({file.data(), file.size()});
    if (dims && dims->width * dims->height > kMaxDecodedPixels) {
      Fail("cannot read image ", path, ": its header declares ", dims->width, "x", dims->height,
           " pixels, more than the ", kMaxDecodedPixels, " an image may have");
    }
  }
  cv::Mat bgr;
  try {
    // IMREAD_COLOR applies the EXIF orientation, drops alpha, replicates grayscale and expands
    // palettes, which is what exif_transpose(...).convert('RGB') does.
    const QuietStderr quiet;
    bgr = cv::imread(path, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    Fail("cannot read image ", path, ": ", e.err);
  }
  if (bgr.empty()) Fail("cannot read image ", path, ": not a valid or supported image file");
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

Image PreprocessRgb(const cv::Mat& rgb8, const Resize& r) {
  return Preprocess(rgb8, r.size, r.square_ok, r.patch_size, "RGB image");
}

Image LoadImage(const std::string& path, const Resize& r) {
  Image image = Preprocess(ReadRgb(path), r.size, r.square_ok, r.patch_size, "image " + path);
  image.path = path;
  return image;
}

std::vector<std::string> ListImages(const std::string& dir) {
  static const std::set<std::string> kExtensions = {".jpg", ".jpeg", ".png", ".bmp",
                                                    ".tif", ".tiff", ".webp"};
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) Fail("cannot list images in ", dir, ": not a directory");
  std::vector<std::string> names;
  try {
    for (const fs::directory_entry& entry : fs::directory_iterator(dir)) {
      if (!entry.is_regular_file()) continue;
      std::string extension = entry.path().extension().string();
      std::transform(extension.begin(), extension.end(), extension.begin(),
                     [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
      if (kExtensions.count(extension)) names.push_back(entry.path().filename().string());
    }
  } catch (const fs::filesystem_error& e) {
    Fail("cannot list images in ", dir, ": ", e.code().message());
  }
  if (names.empty()) {
    Fail("no images (jpg, jpeg, png, bmp, tif, tiff, webp) found in ", dir);
  }
  std::sort(names.begin(), names.end());
  std::vector<std::string> paths;
  paths.reserve(names.size());
  for (const std::string& name : names) paths.push_back((fs::path(dir) / name).string());
  return paths;
}

}  // namespace test3r::image
