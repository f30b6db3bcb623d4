#pragma once

#include <ATen/core/Tensor.h>

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace test3r::image {

// One view prepared exactly like upstream dust3r.utils.image.load_images.
struct Image {
  at::Tensor tensor;  // [1, 3, H, W] float32 RGB, (v / 255 - 0.5) / 0.5, in [-1, 1]
  at::Tensor rgb;     // [H, W, 3] uint8 RGB: the same cropped pixels (e.g. to colour point clouds)
  int height = 0;     // network resolution; upstream's true_shape is [[height, width]]
  int width = 0;
  int original_height = 0;  // the decoded image after EXIF orientation, before resizing
  int original_width = 0;
  // Network pixels -> original pixels. In continuous coordinates, where pixel k spans [k, k + 1):
  //   x_original = (x_network + crop_x) / scale_x,   y_original = (y_network + crop_y) / scale_y
  // (the same sampling geometry as Pillow's resampler). For DUSt3R's integer pixel coordinates
  // (pixel centre at u = column) this reads u_original = (u + 0.5 + crop_x) / scale_x - 0.5.
  // A focal length in network pixels is f / scale_x (resp. f / scale_y) in original pixels.
  double scale_x = 1.0;  // resized width / original width
  double scale_y = 1.0;  // resized height / original height
  double crop_x = 0.0;   // left edge of the crop, in resized pixels (an integer)
  double crop_y = 0.0;   // top edge of the crop, in resized pixels (an integer)
  std::string path;      // the file it came from ("" for PreprocessRgb)
};

// Decodes an image file to CV_8UC3 RGB like upstream's
// exif_transpose(PIL.Image.open(path)).convert('RGB'): EXIF orientation applied, alpha dropped
// (not composited), grayscale replicated, palette expanded. Error naming the file when it is
// missing or cannot be decoded; the decoders' own messages are kept off stderr.
cv::Mat ReadRgb(const std::string& path);

// How views are resized and cropped for the network (model::ModelConfig::Input decides size and
// patch_size for a model).
struct Resize {
  // 224: the short side becomes 224, then a centre square crop (224 x 224); any other size
  // (upstream uses 512): the long side becomes `size`, then a centre crop to multiples of
  // patch_size; square images are cropped to 4:3 (H = 3W/4) unless square_ok.
  int size = 0;
  int patch_size = 0;
  bool square_ok = false;  // upstream load_images(square_ok)
};

// Resizes and centre-crops decoded RGB pixels (CV_8UC3) like upstream load_images. Shrinking uses
// Lanczos, anything else bicubic, both bit-exact with Pillow (see ResizePil). Error when size or
// patch_size is not positive, when the image fits inside one patch (width and height both below
// patch_size), or when the crop would be empty.
Image PreprocessRgb(const cv::Mat& rgb8, const Resize& resize);

// ReadRgb + PreprocessRgb; errors name the file.
Image LoadImage(const std::string& path, const Resize& resize);

// The image files directly inside `dir` (extensions jpg, jpeg, png, bmp, tif, tiff, webp in any
// case), as paths sorted by file name (byte order, like upstream's sorted(os.listdir)). Upstream
// itself accepts only jpg, jpeg and png (and heic/heif with pillow_heif). Error when `dir` is
// not a directory or holds no image.
std::vector<std::string> ListImages(const std::string& dir);

}  // namespace test3r::image
