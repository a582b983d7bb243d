// The fuzz harnesses' one helper: the readers under test take a path, so each input is
// written to a file of its own in /dev/shm (memory) first.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

namespace modalab::fuzz {

// A file holding `data`, removed when this goes out of scope.
class InputFile {
 public:
  InputFile(const uint8_t* data, size_t size, const char* suffix) {
    path_ = "/dev/shm/modalab-fuzz-" + std::to_string(::getpid()) + suffix;
    // A file that cannot be written would make every input a "cannot open" error, and the
    // run would test nothing: stop instead.
    FILE* f = std::fopen(path_.c_str(), "wb");
    if (!f || (size && std::fwrite(data, 1, size, f) != size) || std::fclose(f) != 0) {
      std::perror(path_.c_str());
      std::abort();
    }
  }
  ~InputFile() { std::remove(path_.c_str()); }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// Runs `read`: it succeeds, or fails with a clear error (std::invalid_argument,
// std::runtime_error: the readers' errors), the right answer to a bad file. Anything else
// escapes to the fuzzer as a finding.
template <class Read>
void read_or_clear_error(Read&& read) {
  try {
    read();
  } catch (const std::invalid_argument&) {
  } catch (const std::runtime_error&) {
  }
}

}  // namespace modalab::fuzz
