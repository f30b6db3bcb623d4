#include "test3r/util/format.h"

#include <iomanip>
#include <sstream>

namespace test3r {

std::string FormatSeconds(double s) {
  std::ostringstream o;
  if (s < 1.0)
    o << std::fixed << std::setprecision(1) << s * 1e3 << " ms";
  else
    o << std::fixed << std::setprecision(2) << s << " s";
  return o.str();
}

}  // namespace test3r
