#include "test3r/io/json.h"

#include <cmath>
#include <limits>

#include "test3r/util/error.h"
#include "test3r/util/fs.h"

namespace test3r::io {

namespace {

constexpr const char* kPosInf = "__test3r_+inf__";
constexpr const char* kNegInf = "__test3r_-inf__";
constexpr const char* kNaN = "__test3r_nan__";

// Replaces the bare tokens (outside strings) by marker strings that plain JSON accepts.
std::string QuoteNonFiniteTokens(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  bool in_string = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      out.push_back(c);
      if (c == '\\' && i + 1 < text.size()) {
        out.push_back(text[++i]);
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
      out.push_back(c);
    } else if (text.compare(i, 9, "-Infinity") == 0) {
      out += std::string("\"") + kNegInf + "\"";
      i += 8;
    } else if (text.compare(i, 8, "Infinity") == 0) {
      out += std::string("\"") + kPosInf + "\"";
      i += 7;
    } else if (text.compare(i, 3, "NaN") == 0) {
      out += std::string("\"") + kNaN + "\"";
      i += 2;
    } else {
      out.push_back(c);
    }
  }
  return out;
}

void RestoreNonFinite(nlohmann::json& j) {
  if (j.is_string()) {
    const auto& s = j.get_ref<const std::string&>();
    if (s == kPosInf)
      j = std::numeric_limits<double>::infinity();
    else if (s == kNegInf)
      j = -std::numeric_limits<double>::infinity();
    else if (s == kNaN)
      j = std::numeric_limits<double>::quiet_NaN();
  } else if (j.is_array() || j.is_object()) {
    for (auto& v : j) RestoreNonFinite(v);
  }
}

void MarkNonFinite(nlohmann::json& j) {
  if (j.is_number_float()) {
    const double v = j.get<double>();
    if (std::isnan(v))
      j = kNaN;
    else if (std::isinf(v))
      j = v > 0 ? kPosInf : kNegInf;
  } else if (j.is_array() || j.is_object()) {
    for (auto& v : j) MarkNonFinite(v);
  }
}

void ReplaceAll(std::string& s, const std::string& from, const std::string& to) {
  for (size_t pos = s.find(from); pos != std::string::npos; pos = s.find(from, pos + to.size())) {
    s.replace(pos, from.size(), to);
  }
}

}  // namespace

std::string DumpJsonWithInfinity(const nlohmann::json& json, int indent) {
  nlohmann::json copy = json;
  MarkNonFinite(copy);
  std::string text = copy.dump(indent);
  ReplaceAll(text, std::string("\"") + kPosInf + "\"", "Infinity");
  ReplaceAll(text, std::string("\"") + kNegInf + "\"", "-Infinity");
  ReplaceAll(text, std::string("\"") + kNaN + "\"", "NaN");
  return text;
}

std::string DumpJson(const nlohmann::json& json, int indent) { return json.dump(indent); }

nlohmann::json ParseJsonWithInfinity(const std::string& text, const std::string& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(QuoteNonFiniteTokens(text));
  } catch (const std::exception& e) {
    Fail(path, ": invalid JSON (", e.what(), ")");
  }
  RestoreNonFinite(j);
  return j;
}

nlohmann::json ReadJsonFile(const std::string& path) {
  return ParseJsonWithInfinity(ReadFile(path), path);
}

}  // namespace test3r::io
