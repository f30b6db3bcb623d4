#pragma once

// Shared by the libFuzzer targets (fuzz/*_fuzz.cc, built with -DTEST3R_FUZZ=ON). A test3r::Error is
// the parsers' documented answer to bad input, so it is swallowed; anything else (another
// exception, a crash, a sanitizer report, a leak) reaches libFuzzer and is a finding.

#include <cstddef>
#include <cstdint>
#include <string>

#include "test3r/util/error.h"

// Each target defines this; it may throw test3r::Error.
void FuzzOne(const std::string& input);

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    FuzzOne(std::string(reinterpret_cast<const char*>(data), size));
  } catch (const test3r::Error&) {
  }
  return 0;
}
