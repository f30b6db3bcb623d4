#include "test3r/image/image_header.h"

namespace test3r::image {
namespace {

// Bounds-checked reads: every accessor returns nullopt past the end.
class Bytes {
 public:
  explicit Bytes(std::string_view data) : data_(data) {}
  bool Has(size_t offset, size_t n) const {
    return offset <= data_.size() && n <= data_.size() - offset;
  }
  bool Matches(size_t offset, std::string_view s) const {
    return Has(offset, s.size()) && data_.substr(offset, s.size()) == s;
  }
  std::optional<uint32_t> Uint(size_t offset, int n, bool big_endian) const {
    if (!Has(offset, static_cast<size_t>(n))) return std::nullopt;
    uint32_t v = 0;
    for (int i = 0; i < n; ++i) {
      const uint32_t byte =
          static_cast<unsigned char>(data_[offset + (big_endian ? i : n - 1 - i)]);
      v = (v << 8) | byte;
    }
    return v;
  }
  size_t size() const { return data_.size(); }

 private:
  std::string_view data_;
};

std::optional<ImageDims> Dims(std::optional<uint32_t> w, std::optional<uint32_t> h) {
  if (!w || !h) return std::nullopt;
  return ImageDims{*w, *h};
}

std::optional<ImageDims> Png(const Bytes& b) {
  if (!b.Matches(12, "IHDR")) return std::nullopt;
  return Dims(b.Uint(16, 4, true), b.Uint(20, 4, true));
}

std::optional<ImageDims> Jpeg(const Bytes& b) {
  size_t pos = 2;
  while (b.Has(pos, 2)) {
    if (*b.Uint(pos, 1, true) != 0xFF) return std::nullopt;
    const uint32_t marker = *b.Uint(pos + 1, 1, true);
    if (marker == 0xFF) {  // fill byte
      ++pos;
      continue;
    }
    pos += 2;
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD8)) continue;  // no length
    if (marker == 0xD9 || marker == 0xDA) return std::nullopt;  // end, or scan data before a frame
    const auto length = b.Uint(pos, 2, true);
    if (!length || *length < 2) return std::nullopt;
    const bool frame =
        marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (frame) return Dims(b.Uint(pos + 5, 2, true), b.Uint(pos + 3, 2, true));
    pos += *length;
  }
  return std::nullopt;
}

std::optional<ImageDims> Bmp(const Bytes& b) {
  const auto header = b.Uint(14, 4, false);
  if (!header) return std::nullopt;
  if (*header == 12) return Dims(b.Uint(18, 2, false), b.Uint(20, 2, false));  // OS/2 core header
  const auto w = b.Uint(18, 4, false), h = b.Uint(22, 4, false);
  if (!w || !h) return std::nullopt;
  // Signed: a negative height is a top-down bitmap.
  const int64_t width = static_cast<int32_t>(*w), height = static_cast<int32_t>(*h);
  return ImageDims{width < 0 ? -width : width, height < 0 ? -height : height};
}

std::optional<ImageDims> Webp(const Bytes& b) {
  if (b.Matches(12, "VP8X")) {
    const auto w = b.Uint(24, 3, false), h = b.Uint(27, 3, false);
    if (!w || !h) return std::nullopt;
    return ImageDims{int64_t{*w} + 1, int64_t{*h} + 1};
  }
  if (b.Matches(12, "VP8L")) {
    const auto bits = b.Uint(21, 4, false);
    if (!bits) return std::nullopt;
    return ImageDims{int64_t{*bits & 0x3FFF} + 1, int64_t{(*bits >> 14) & 0x3FFF} + 1};
  }
  if (b.Matches(12, "VP8 ") && b.Matches(23, "\x9d\x01\x2a")) {  // after the key frame's start code
    const auto w = b.Uint(26, 2, false), h = b.Uint(28, 2, false);
    if (!w || !h) return std::nullopt;
    return ImageDims{*w & 0x3FFF, *h & 0x3FFF};
  }
  return std::nullopt;
}

std::optional<ImageDims> Tiff(const Bytes& b, bool big_endian) {
  const auto ifd = b.Uint(4, 4, big_endian);
  if (!ifd) return std::nullopt;
  const auto count = b.Uint(*ifd, 2, big_endian);
  if (!count) return std::nullopt;
  std::optional<uint32_t> width, height;
  for (uint32_t i = 0; i < *count; ++i) {
    const size_t entry = size_t{*ifd} + 2 + 12 * size_t{i};
    const auto tag = b.Uint(entry, 2, big_endian), type = b.Uint(entry + 2, 2, big_endian);
    if (!tag || !type) return std::nullopt;
    if (*tag != 256 && *tag != 257) continue;
    // SHORT values sit in the first two bytes of the value field, LONG in all four.
    const auto value = *type == 3   ? b.Uint(entry + 8, 2, big_endian)
                       : *type == 4 ? b.Uint(entry + 8, 4, big_endian)
                                    : std::nullopt;
    (*tag == 256 ? width : height) = value;
  }
  return Dims(width, height);
}

}  // namespace

std::optional<ImageDims> ReadImageDims(std::string_view file) {
  const Bytes b(file);
  if (b.Matches(0, "\x89PNG\r\n\x1a\n")) return Png(b);
  if (b.Matches(0, "\xFF\xD8")) return Jpeg(b);
  if (b.Matches(0, "BM")) return Bmp(b);
  if (b.Matches(0, "RIFF") && b.Matches(8, "WEBP")) return Webp(b);
  if (b.Matches(0, std::string_view("II*\0", 4))) return Tiff(b, false);
  if (b.Matches(0, std::string_view("MM\0*", 4))) return Tiff(b, true);
  return std::nullopt;
}

}  // namespace test3r::image
