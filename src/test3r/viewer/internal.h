#pragma once

// The viewer's internals, shared with its tests.

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace test3r::viewer::detail {

// The files the page needs, compiled in at build time (cmake/Viewer.cmake generates Assets()).
struct Asset {
  const char* name;  // an import map key for modules ("three", "test3r/viewer.js"), else a name
  std::string_view bytes;
  bool module;  // a JavaScript module, given to the page through its import map
};
const std::vector<Asset>& Assets();
const char* ThreeVersion();  // three.js's package version, e.g. "0.187.0"
// The asset called `name`; an Error when there is none.
std::string_view AssetBytes(std::string_view name);

// Standard base64 (RFC 4648, with padding).
std::string EncodeBase64(std::string_view bytes);

// Indices of a uniform subsample of n items: all of them when n <= max_count, else max_count
// indices spread evenly over [0, n) (index k * n / max_count), in increasing order.
std::vector<size_t> SubsampleIndices(size_t n, size_t max_count);

// JSON text made safe inside <script>: every '<' becomes \u003c (JSON has '<' only in strings).
std::string EscapeForScript(std::string json);

}  // namespace test3r::viewer::detail
