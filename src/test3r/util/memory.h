#pragma once

// Process memory: the glibc allocator setting for tensor loops, and current and peak resident
// memory.

namespace test3r {

// Process-wide, once, on glibc: keep freed heap blocks (mmap threshold 32 MB, trim threshold
// 256 MB) instead of handing them back to the OS and page-faulting them in again on the next
// iteration of a loop that reallocates the same large tensors (alignment, inference batches,
// training steps); that makes such CPU loops about 3-4x faster. Idempotent; no-op outside glibc.
void TuneMallocForTensorLoops();

// Peak resident set size of this process in MB (VmHWM), since the start or the last
// ResetPeakResidentMemory.
double PeakResidentMemoryMb();
// Current resident set size of this process in MB (/proc/self/statm); 0 where unsupported.
double CurrentResidentMemoryMb();
// Starts a new peak measurement (Linux: writes 5 to /proc/self/clear_refs); no-op where
// unsupported.
void ResetPeakResidentMemory();

}  // namespace test3r
