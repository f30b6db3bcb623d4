#pragma once

namespace test3r {

// LibTorch's OpenMP workers and OpenBLAS's own pthreads busy-wait for each other between
// operations; on a small or shared machine that makes the network ~10x slower (see
// docs/performance.md). libgomp reads OMP_WAIT_POLICY only when it is loaded, so a program calls
// this first thing in main(): unless the user set OMP_WAIT_POLICY, it sets it to PASSIVE and
// re-executes itself once. Returns normally when nothing had to be done (or exec failed).
void EnsurePassiveOpenMpWait(char** argv);

}  // namespace test3r
