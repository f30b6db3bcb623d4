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
std::string DumpJsonWithInfinity(const nlohmann::json& json, int indent = 2);

}  // namespace test3r::io
