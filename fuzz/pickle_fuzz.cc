// The unpickler of .pth checkpoints (data.pkl), and the bounded printer that renders its (possibly
// cyclic) value tree in messages.

#include "fuzz/fuzz_main.h"
#include "test3r/io/pickle.h"

void FuzzOne(const std::string& input) {
  test3r::io::UnpickleLimits limits;
  limits.max_nodes = 1 << 16;  // keep one input's memory small; the limits are checked either way
  limits.max_stack = 1 << 16;
  limits.max_memo = 1 << 16;
  const auto pickle = test3r::io::Unpickle(input.data(), input.size(), "fuzz", limits);
  test3r::io::PickleDebugString(pickle.root(), 200);
  pickle.root().Lookup("model");
}
