#pragma once

#include <cstddef>
#include <functional>
#include <string>

namespace test3r {

// Reads a whole file; fails with an Error naming the file.
std::string ReadFile(const std::string& path);

// Writes through a temporary file in the same directory and renames it into place, so that a
// failure never leaves a half-written output behind.
void WriteFileAtomic(const std::string& path, const std::string& bytes);
void WriteFileAtomic(const std::string& path,
                     const std::function<void(const std::string& tmp_path)>& writer);

// Checks, before any work is done and without creating anything, that `dir` can be created (or
// exists) and files can be written in it: the nearest existing ancestor is a writable directory.
// Error naming `dir` otherwise.
void CheckOutputDirectory(const std::string& dir);
// The same for an output file: its directory exists and is writable, and `path` is not a
// directory. `what` names it in the error (e.g. a flag).
void CheckOutputFile(const std::string& path, const std::string& what);

// Read-only memory map of a file (the whole file); unmapped on destruction.
class MappedFile {
 public:
  explicit MappedFile(const std::string& path);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  const char* data() const { return data_; }
  size_t size() const { return size_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  const char* data_ = nullptr;
  size_t size_ = 0;
};

}  // namespace test3r
