// cameras.json (reconstruct --poses): JSON with Infinity, then the entry checks of
// ParseCamerasJson (the torch-free half of recon::ReadCamerasJson).

#include "fuzz/fuzz_main.h"
#include "test3r/io/json.h"
#include "test3r/recon/cameras_json.h"

void FuzzOne(const std::string& input) {
  test3r::recon::ParseCamerasJson(test3r::io::ParseJsonWithInfinity(input, "fuzz"), "fuzz");
}
