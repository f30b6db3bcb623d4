#include "test3r/util/threads.h"

#include <unistd.h>

#include <cstdlib>

namespace test3r {

void EnsurePassiveOpenMpWait(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY") != nullptr) return;
  ::setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
  ::execv("/proc/self/exe", argv);
  // exec failed (e.g. no /proc): carry on with the default policy.
}

}  // namespace test3r
