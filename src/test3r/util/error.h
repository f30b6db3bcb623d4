#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace test3r {

// Every user-facing failure (bad file, bad value) is reported as one line: what, and which
// file/value.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

namespace detail {
inline void Append(std::ostringstream&) {}
template <typename T, typename... Rest>
void Append(std::ostringstream& out, const T& first, const Rest&... rest) {
  out << first;
  Append(out, rest...);
}
}  // namespace detail

// Builds the message from its parts, stream style: Fail("cannot read ", path, ": ", why).
template <typename... Parts>
[[noreturn]] void Fail(const Parts&... parts) {
  std::ostringstream out;
  detail::Append(out, parts...);
  throw Error(out.str());
}

}  // namespace test3r
