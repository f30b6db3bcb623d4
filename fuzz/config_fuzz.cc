// config.json of a model folder: JSON (with Infinity), then the keys and checks of
// ModelConfig::FromJson. An accepted config must survive its own ToJson round trip.

#include <cstdlib>

#include "fuzz/fuzz_main.h"
#include "test3r/io/json.h"
#include "test3r/model/config.h"

void FuzzOne(const std::string& input) {
  using test3r::model::ModelConfig;
  const ModelConfig config =
      ModelConfig::FromJson(test3r::io::ParseJsonWithInfinity(input, "fuzz"), "fuzz");
  config.Summary();
  config.enc_mlp_dim();
  config.dec_mlp_dim();
  try {
    config.Input(0);
  } catch (const test3r::Error&) {
  }
  try {
    ModelConfig::FromJson(config.ToJson(), "fuzz-roundtrip");
  } catch (const test3r::Error&) {
    std::abort();  // ToJson wrote a config that FromJson refuses
  }
}
