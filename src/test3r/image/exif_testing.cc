#include "test3r/image/exif_testing.h"

#include <libexif/exif-data.h>

#include <cstdlib>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace test3r::image::testing {

namespace {

// A new entry of `count` values of `format` in the EXIF sub-IFD; its data is zeroed.
unsigned char* AddEntry(ExifData* data, ExifTag tag, ExifFormat format) {
  ExifEntry* e = exif_entry_new();
  e->tag = tag;
  e->format = format;
  e->components = 1;
  e->size = exif_format_get_size(format);
  e->data = static_cast<unsigned char*>(std::calloc(1, e->size));  // libexif's default allocator
  exif_content_add_entry(data->ifd[EXIF_IFD_EXIF], e);
  exif_entry_unref(e);
  return e->data;
}

}  // namespace

std::string JpegWithExif(const cv::Mat& bgr, const ExifTags& tags) {
  std::vector<uint8_t> jpeg;
  if (!cv::imencode(".jpg", bgr, jpeg) || jpeg.size() < 2) Fail("cannot encode a test JPEG");
  ExifData* data = exif_data_new();
  exif_data_unset_option(data, EXIF_DATA_OPTION_FOLLOW_SPECIFICATION);
  exif_data_set_byte_order(data, EXIF_BYTE_ORDER_INTEL);
  const ExifByteOrder order = exif_data_get_byte_order(data);
  if (tags.focal35)
    exif_set_short(AddEntry(data, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM, EXIF_FORMAT_SHORT), order,
                   *tags.focal35);
  if (tags.focal)
    exif_set_rational(AddEntry(data, EXIF_TAG_FOCAL_LENGTH, EXIF_FORMAT_RATIONAL), order,
                      {tags.focal->first, tags.focal->second});
  if (tags.plane_x)
    exif_set_rational(AddEntry(data, EXIF_TAG_FOCAL_PLANE_X_RESOLUTION, EXIF_FORMAT_RATIONAL),
                      order, {tags.plane_x->first, tags.plane_x->second});
  if (tags.plane_unit)
    exif_set_short(AddEntry(data, EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT, EXIF_FORMAT_SHORT), order,
                   *tags.plane_unit);
  unsigned char* exif = nullptr;
  unsigned int size = 0;
  exif_data_save_data(data, &exif, &size);  // "Exif\0\0" + TIFF header + IFDs
  exif_data_unref(data);
  if (exif == nullptr || size == 0 || size + 2 > 0xffff) Fail("cannot build the test EXIF data");
  std::string out(reinterpret_cast<const char*>(jpeg.data()), 2);  // SOI
  const unsigned int length = size + 2;  // the segment length counts its own two bytes
  out += "\xff\xe1";
  out += static_cast<char>(length >> 8);
  out += static_cast<char>(length & 0xff);
  out.append(reinterpret_cast<const char*>(exif), size);
  std::free(exif);
  out.append(reinterpret_cast<const char*>(jpeg.data()) + 2, jpeg.size() - 2);
  return out;
}

void WriteJpegWithExif(const std::string& path, const cv::Mat& bgr, const ExifTags& tags) {
  WriteFileAtomic(path, JpegWithExif(bgr, tags));
}

}  // namespace test3r::image::testing
