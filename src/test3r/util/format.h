#pragma once

#include <string>

namespace test3r {

// "12.3 ms" below a second, "1.23 s" from a second on.
std::string FormatSeconds(double seconds);

}  // namespace test3r
