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

// A bad value of a named option. `option` is the library's name for it, the field of its options
// struct (e.g. "size", "align.niter", "ttt.lr"); front ends spell it their own way (a CLI flag, a
// Python keyword) with Message(). what() uses the library name.
class OptionError : public Error {
 public:
  OptionError(const std::string& option, const std::string& value, const std::string& problem)
      : Error(option + " " + value + ": " + problem),
        option_(option),
        value_(value),
        problem_(problem) {}
  const std::string& option() const { return option_; }
  std::string Message(const std::string& spelling) const {
    return spelling + " " + value_ + ": " + problem_;
  }

 private:
  std::string option_, value_, problem_;
};

namespace detail {
inline void Append(std::ostringstream&) {}
template <typename T, typename... Rest>
void Append(std::ostringstream& out, const T& first, const Rest&... rest) {
  out << first;
  Append(out, rest...);
}
template <typename... Parts>
std::string Concat(const Parts&... parts) {
  std::ostringstream out;
  Append(out, parts...);
  return out.str();
}
}  // namespace detail

// Builds the message from its parts, stream style: Fail("cannot read ", path, ": ", why).
template <typename... Parts>
[[noreturn]] void Fail(const Parts&... parts) {
  throw Error(detail::Concat(parts...));
}

// FailOption("ttt.lr", lr, "must be > 0") -> OptionError "ttt.lr 0: must be > 0".
template <typename T, typename... Parts>
[[noreturn]] void FailOption(const std::string& option, const T& value, const Parts&... problem) {
  throw OptionError(option, detail::Concat(value), detail::Concat(problem...));
}

}  // namespace test3r
