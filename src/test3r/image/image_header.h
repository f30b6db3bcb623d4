#pragma once

// The pixel size an image file declares in its header, read without decoding it, so that a tiny
// file declaring a gigapixel image is refused before the decoder allocates. No LibTorch, no
// OpenCV: the fuzz and sanitizer builds link it alone.

#include <cstdint>
#include <optional>
#include <string_view>

namespace test3r::image {

struct ImageDims {
  int64_t width = 0;
  int64_t height = 0;
};

// PNG (IHDR), JPEG (the first SOFn frame header), BMP, WebP (VP8, VP8L, VP8X) and TIFF (the first
// IFD). nullopt for another format or a header cut short: the decoder then reports the file.
std::optional<ImageDims> ReadImageDims(std::string_view file);

// Decoded pixels any image may have (256 megapixels: 768 MB as 8-bit RGB). Phone photos have at
// most 200.
inline constexpr int64_t kMaxDecodedPixels = int64_t{256} * 1024 * 1024;

}  // namespace test3r::image
