#pragma once

// JPEG files with EXIF focal tags for tests: OpenCV cannot write EXIF, so libexif builds the
// APP1 segment (exif_data_save_data) and it is put after the JPEG's SOI marker.

#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <utility>

namespace test3r::image::testing {

struct ExifTags {
  std::optional<uint16_t> focal35;                       // FocalLengthIn35mmFilm (SHORT)
  std::optional<std::pair<uint32_t, uint32_t>> focal;    // FocalLength (RATIONAL, mm)
  std::optional<std::pair<uint32_t, uint32_t>> plane_x;  // FocalPlaneXResolution (RATIONAL)
  std::optional<uint16_t> plane_unit;                    // FocalPlaneResolutionUnit (SHORT)
};

// The JPEG bytes of `bgr` (CV_8UC3) with those tags in its EXIF data.
std::string JpegWithExif(const cv::Mat& bgr, const ExifTags& tags);
// The same, written to `path`.
void WriteJpegWithExif(const std::string& path, const cv::Mat& bgr, const ExifTags& tags);

}  // namespace test3r::image::testing
