#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace test3r::io {

// Parses JSON that may contain Python's json tokens Infinity, -Infinity and NaN (as in the Hugging
// Face DUSt3R config.json); they become the numbers +-inf / nan. `path` names the file in errors.
nlohmann::json ParseJsonWithInfinity(const std::string& text, const std::string& path);
nlohmann::json ReadJsonFile(const std::string& path);
// The inverse: non-finite numbers are written as Infinity / -Infinity / NaN (Python's json module
// and ParseJsonWithInfinity read them back).
// Only for config.json, whose Hugging Face form holds Infinity.
std::string DumpJsonWithInfinity(const nlohmann::json& json, int indent = 2);
// Standard JSON for every other output (cameras.json, metrics, eval results): a non-finite
// number is written as null, so any JSON reader accepts the file.
std::string DumpJson(const nlohmann::json& json, int indent = 2);

}  // namespace test3r::io
