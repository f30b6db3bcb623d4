#pragma once

// Focal lengths from the EXIF data of a photo, read with libexif (a focal prior for the
// alignment: recon::ReconstructOptions::focal_prior).
//
// Conventions: FocalLengthIn35mmFilm is the focal length a 36 x 24 mm frame would need for the
// same field of view; cameras compute it with the crop factor of the diagonals (43.27 mm over the
// sensor's diagonal; exiftool's ScaleFactor35efl does the same), so it converts through the
// image's diagonal, f_px = f35 * hypot(W, H) / hypot(36, 24), which also holds for 4:3 and 16:9
// sensors (through the long side, f35 * max(W, H) / 36, is the same only for 3:2). Without it,
// FocalLength (mm) times FocalPlaneXResolution (pixels per FocalPlaneResolutionUnit: inch by
// default, cm, mm, um) gives pixels. Both describe the image as the camera wrote it: a photo
// cropped or resized afterwards with its EXIF kept gets the camera's focal.

#include <optional>
#include <string>

#include "test3r/image/image.h"

namespace test3r::image {

// A usable 35 mm equivalent focal lies in [kMinExifFocal35, kMaxExifFocal35] mm (a 5 mm
// equivalent is a 166 degree diagonal field of view, 2000 mm about 1.2 degrees).
inline constexpr double kMinExifFocal35 = 5;
inline constexpr double kMaxExifFocal35 = 2000;

struct ExifFocal {
  double pixels = 0;   // in the pixels of the decoded image (width x height)
  double mm35 = 0;     // 35 mm equivalent (as written, or computed from FocalLength)
  std::string source;  // "FocalLengthIn35mmFilm" or "FocalLength and FocalPlaneXResolution"
};

// The focal length in `path`'s EXIF data for the decoded image of width x height pixels (after
// EXIF orientation: the diagonal does not change). nullopt, with the reason in `why`, when the
// file has no EXIF data or no usable focal: no tag, or 0 (EXIF's "unknown", also what manual
// lenses write), FocalLength without FocalPlaneXResolution. An Error naming the file and the
// value for a focal outside [5, 2000] mm 35 mm equivalent or a rational with denominator 0.
std::optional<ExifFocal> ReadExifFocal(const std::string& path, int width, int height,
                                       std::string* why = nullptr);

// The focal of `image` (loaded from its file by LoadImage) in network pixels: ReadExifFocal at the
// original size, times scale_x (the crop does not change it).
std::optional<double> ExifFocalInNetworkPixels(const Image& image, std::string* why = nullptr);

}  // namespace test3r::image
