// Python literals and the args.model string of official .pth checkpoints
// ("AsymmetricCroCo3DStereo(pos_embed='RoPE100', ...)"), through to the model config they give.

#include "fuzz/fuzz_main.h"
#include "test3r/io/python_literal.h"
#include "test3r/model/config.h"

void FuzzOne(const std::string& input) {
  try {
    test3r::io::ParsePythonLiteral(input);
  } catch (const test3r::Error&) {
  }
  const auto json = test3r::model::ModelConfigFromPthArgs(input);
  test3r::model::ModelConfig::FromJson(json, "fuzz");
}
