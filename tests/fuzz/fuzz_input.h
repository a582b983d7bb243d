// The fuzz harnesses' one helper: the readers under test take a path, so each input is
// written to a file of its own in /dev/shm (memory) first.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

namespace modalab::fuzz {

// A file holding `data`, removed when this goes out of scope.
class InputFile {
 public:
  InputFile(const uint8_t* data, size_t size, const char* suffix) {
    path_ = "/dev/shm/modalab-fuzz-" + std::to_string(::getpid()) + suffix;
    if (FILE* f = std::fopen(path_.c_str(), "wb")) {
      if (size) std::fwrite(data, 1, size, f);
      std::fclose(f);
    }
  }
  ~InputFile() { std::remove(path_.c_str()); }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace modalab::fuzz
