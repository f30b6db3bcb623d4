#pragma once

// Reads the model constructor string stored in the args of official DUSt3R / MASt3R checkpoints,
// e.g. "AsymmetricCroCo3DStereo(pos_embed='RoPE100', img_size=(512, 512), depth_mode=('exp', -inf,
// inf), ...)", without Python. No LibTorch here.

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace test3r::io {

// Parses a Python literal: int, float (including inf / -inf / nan), str ('...' or "...", with the
// usual backslash escapes, adjacent literals concatenated), True / False / None, tuple and list
// (JSON arrays; a parenthesised value without a comma is the value itself, as in Python), dict with
// str keys (JSON object). Infinities become the JSON numbers +-inf (nlohmann keeps them in memory;
// dump() prints them as null). One-line test3r::Error on anything else.
nlohmann::json ParsePythonLiteral(const std::string& text);

// Parses "ClassName(key=value, ...)" (keyword arguments only, values as above) into a JSON object
// of the keyword arguments (a repeated keyword is an error, as in Python); the class name (dotted
// names kept whole) goes to *class_name when given.
nlohmann::json ParseModelString(const std::string& model_string, std::string* class_name = nullptr);

// `s` for an error message: bytes outside printable ASCII shown as '?', cut after max_len.
std::string Printable(std::string_view s, size_t max_len = 60);

}  // namespace test3r::io
