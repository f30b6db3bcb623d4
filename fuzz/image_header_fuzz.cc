// Image file headers (PNG, JPEG, BMP, WebP, TIFF): the declared size read before decoding.

#include <cstdlib>

#include "fuzz/fuzz_main.h"
#include "test3r/image/image_header.h"

void FuzzOne(const std::string& input) {
  const auto dims = test3r::image::ReadImageDims(input);
  if (dims && (dims->width < 0 || dims->height < 0)) std::abort();
}
