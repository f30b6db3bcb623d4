// JSON with Python's Infinity / -Infinity / NaN (config.json, cameras.json, trainer state). What
// parses must be written back in a form that parses again.

#include <cstdlib>

#include "fuzz/fuzz_main.h"
#include "test3r/io/json.h"

void FuzzOne(const std::string& input) {
  const auto json = test3r::io::ParseJsonWithInfinity(input, "fuzz");
  const std::string dumped = test3r::io::DumpJsonWithInfinity(json);
  try {
    test3r::io::ParseJsonWithInfinity(dumped, "fuzz-dumped");
  } catch (const test3r::Error&) {
    std::abort();  // the writer produced something its reader refuses
  }
}
