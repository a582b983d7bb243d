#include "core/io/text_file.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <stdexcept>

namespace modalab::core::io {

std::string system_reason(const char* fallback) {
  return errno != 0 ? std::strerror(errno) : fallback;
}

bool read_file_bytes(const std::filesystem::path& file, std::string& content, std::string& reason) {
  // A directory opens as a stream on Linux and fails only on the first read.
  std::error_code ec;
  if (std::filesystem::is_directory(file, ec)) {
    reason = "it is a directory";
    return false;
  }
  errno = 0;
  std::ifstream in(file, std::ios::binary);
  if (!in) {
    reason = system_reason("cannot open it");
    return false;
  }
  // In 1 MiB reads into a string reserved to the file's size (an ostringstream of the
  // rdbuf grew by copies: 0.5 s for an 80 MB model); a file that grows or shrinks
  // meanwhile (or has no size, as /proc's) is read to its end all the same.
  content.clear();
  constexpr std::size_t kChunk = 1 << 20;
  if (const auto size = std::filesystem::file_size(file, ec); !ec) content.reserve(size + kChunk);
  std::size_t used = 0;
  while (in) {
    content.resize(used + kChunk);
    in.read(content.data() + used, std::streamsize(kChunk));
    used += std::size_t(in.gcount());
  }
  content.resize(used);
  if (in.bad()) {
    reason = "read error (" + system_reason("unknown reason") + ")";
    return false;
  }
  return true;
}

std::string read_text_file(const std::filesystem::path& file, const std::string& what) {
  std::string content, reason;
  if (!read_file_bytes(file, content, reason))
    throw std::invalid_argument(file.string() + ": cannot read " + what + ": " + reason);
  return content;
}

}  // namespace modalab::core::io
