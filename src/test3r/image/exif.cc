#include "test3r/image/exif.h"

#include <libexif/exif-data.h>
#include <libexif/exif-loader.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <sstream>

#include "test3r/util/error.h"

namespace test3r::image {

namespace {

struct ExifDataUnref {
  void operator()(ExifData* d) const { exif_data_unref(d); }
};
struct ExifLoaderUnref {
  void operator()(ExifLoader* l) const { exif_loader_unref(l); }
};

// The EXIF sub-IFD first, then IFD0 (some writers put the tags there); never IFD1 (the thumbnail).
ExifEntry* Find(ExifData* data, ExifTag tag) {
  for (const ExifIfd ifd : {EXIF_IFD_EXIF, EXIF_IFD_0})
    if (ExifEntry* e = exif_content_get_entry(data->ifd[ifd], tag)) return e;
  return nullptr;
}

// An unsigned integer tag (SHORT or LONG), nullopt when absent or of another format.
std::optional<double> Integer(ExifData* data, ExifTag tag) {
  const ExifEntry* e = Find(data, tag);
  if (e == nullptr || e->components < 1 || e->data == nullptr) return std::nullopt;
  const ExifByteOrder order = exif_data_get_byte_order(data);
  if (e->format == EXIF_FORMAT_SHORT && e->size >= 2) return exif_get_short(e->data, order);
  if (e->format == EXIF_FORMAT_LONG && e->size >= 4) return exif_get_long(e->data, order);
  return std::nullopt;
}

// An unsigned rational tag; NaN for a denominator of 0.
std::optional<double> Rational(ExifData* data, ExifTag tag) {
  const ExifEntry* e = Find(data, tag);
  if (e == nullptr || e->components < 1 || e->data == nullptr) return std::nullopt;
  if (e->format != EXIF_FORMAT_RATIONAL || e->size < 8) return std::nullopt;
  const ExifRational r = exif_get_rational(e->data, exif_data_get_byte_order(data));
  if (r.denominator == 0) return std::nan("");
  return static_cast<double>(r.numerator) / r.denominator;
}

std::string Str(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

std::optional<ExifFocal> ReadExifFocal(const std::string& path, int width, int height,
                                       std::string* why) {
  auto no = [&](const std::string& reason) -> std::optional<ExifFocal> {
    if (why) *why = reason;
    return std::nullopt;
  };
  if (width <= 0 || height <= 0) Fail(path, ": image size ", width, "x", height);
  // The loader finds the APP1 segment (JPEG) without decoding; a file without one gives no data.
  std::unique_ptr<ExifLoader, ExifLoaderUnref> loader(exif_loader_new());
  if (!loader) Fail(path, ": out of memory reading EXIF data");
  exif_loader_write_file(loader.get(), path.c_str());
  const unsigned char* buf = nullptr;
  unsigned int size = 0;
  exif_loader_get_buf(loader.get(), &buf, &size);
  if (buf == nullptr || size == 0) return no("no EXIF data");
  std::unique_ptr<ExifData, ExifDataUnref> data(exif_data_new());
  if (!data) Fail(path, ": out of memory reading EXIF data");
  // As written: no tags added with default values, none dropped.
  exif_data_unset_option(data.get(), EXIF_DATA_OPTION_FOLLOW_SPECIFICATION);
  exif_data_unset_option(data.get(), EXIF_DATA_OPTION_IGNORE_UNKNOWN_TAGS);
  exif_data_load_data(data.get(), buf, size);

  const double diagonal = std::hypot(static_cast<double>(width), static_cast<double>(height));
  const double diagonal35 = std::hypot(36.0, 24.0);  // 43.27 mm
  // `what` names the tags and values; `computed`: f35 was derived from them (then it is shown).
  auto check = [&](double f35, const std::string& what, bool computed) {
    if (!(f35 >= kMinExifFocal35 && f35 <= kMaxExifFocal35))
      Fail(path, ": EXIF ", what, " is not a usable focal length (",
           computed ? Str(f35) + " mm 35 mm equivalent; " : std::string(), "expected ",
           Str(kMinExifFocal35), " to ", Str(kMaxExifFocal35), " mm 35 mm equivalent)");
  };

  const std::optional<double> f35 = Integer(data.get(), EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM);
  if (f35 && *f35 > 0) {  // 0 is EXIF's "unknown"
    check(*f35, "FocalLengthIn35mmFilm " + Str(*f35) + " mm", false);
    return ExifFocal{*f35 * diagonal / diagonal35, *f35, "FocalLengthIn35mmFilm"};
  }
  const std::optional<double> mm = Rational(data.get(), EXIF_TAG_FOCAL_LENGTH);
  if (!mm) return no("no FocalLength or FocalLengthIn35mmFilm in its EXIF data");
  if (std::isnan(*mm)) Fail(path, ": EXIF FocalLength has a denominator of 0");
  if (*mm == 0) return no("its EXIF FocalLength is 0 (unknown)");
  const std::optional<double> res = Rational(data.get(), EXIF_TAG_FOCAL_PLANE_X_RESOLUTION);
  if (!res || *res == 0)
    return no("its EXIF data has FocalLength but no FocalPlaneXResolution (the sensor size)");
  if (std::isnan(*res)) Fail(path, ": EXIF FocalPlaneXResolution has a denominator of 0");
  const double unit = Integer(data.get(), EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT).value_or(2);
  double unit_mm = 0;
  if (unit == 2) unit_mm = 25.4;  // inch (the default)
  if (unit == 3) unit_mm = 10;    // cm
  if (unit == 4) unit_mm = 1;     // mm (EXIF 2.3 extension)
  if (unit == 5) unit_mm = 1e-3;  // um
  if (unit_mm == 0) Fail(path, ": EXIF FocalPlaneResolutionUnit ", Str(unit), " is not a unit");
  const double pixels = *mm * *res / unit_mm;
  const double equivalent = pixels * diagonal35 / diagonal;
  check(equivalent,
        "FocalLength " + Str(*mm) + " mm with FocalPlaneXResolution " + Str(*res) + " per " +
            Str(unit_mm) + " mm",
        true);
  return ExifFocal{pixels, equivalent, "FocalLength and FocalPlaneXResolution"};
}

std::optional<double> ExifFocalInNetworkPixels(const Image& image, std::string* why) {
  if (image.path.empty()) {
    if (why) *why = "no file";
    return std::nullopt;
  }
  std::error_code ec;
  if (!std::filesystem::is_regular_file(image.path, ec)) {
    if (why) *why = "the file is not there";
    return std::nullopt;
  }
  const auto f = ReadExifFocal(image.path, image.original_width, image.original_height, why);
  if (!f) return std::nullopt;
  return f->pixels * image.scale_x;
}

}  // namespace test3r::image
