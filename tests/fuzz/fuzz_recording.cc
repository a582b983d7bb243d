// libFuzzer harness: the camera recording readers of core/io/recording.cc (Photron .cih /
// .cihx + .mraw, Phantom .cine), through an in-memory io::ByteFile (the readers' one way to
// a file). An input starting "CI" is a .cine; otherwise it is a Photron header, .cih text
// up to its "END" line or a .cihx up to "</cih>", and the bytes after it are the .mraw.
// Every frame is decoded (at most 64). std::invalid_argument / std::runtime_error /
// std::out_of_range are the right answers to a bad file; anything else is a finding.
#include <algorithm>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>

#include "core/io/recording.h"
#include "core/io/recording_internal.h"
#include "fuzz_input.h"

namespace modalab::core::io::detail {
// recording.cc's dispatch names the OpenCV-backed readers, which this harness does not
// build (OpenCV is not instrumented): stand-ins that are never called.
std::unique_ptr<FrameSource> open_image_sequence(const std::string& s, const RecordingOptions&) {
  throw std::invalid_argument(s + ": not in this harness");
}
std::unique_ptr<FrameSource> open_video_file(const std::string& s, const RecordingOptions&) {
  throw std::invalid_argument(s + ": not in this harness");
}
}  // namespace modalab::core::io::detail

namespace {
using namespace modalab::core::io;

class MemoryFile : public ByteFile {
 public:
  explicit MemoryFile(std::string bytes) : bytes_(std::move(bytes)) {}
  std::uint64_t size() const override { return bytes_.size(); }
  bool read_at(std::uint64_t offset, std::size_t n, char* out, std::string& reason) override {
    if (offset > bytes_.size() || n > bytes_.size() - offset) {
      reason = "beyond the end";
      return false;
    }
    std::memcpy(out, bytes_.data() + offset, n);
    return true;
  }

 private:
  std::string bytes_;
};
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  std::string main_file = input, raw, name = "fuzz.cine";
  if (input.rfind("CI", 0) != 0) {
    const auto cihx = input.find("</cih>");
    const auto end_line = input.find("\nEND\n");
    const std::size_t end = cihx != std::string::npos       ? cihx + 6
                            : end_line != std::string::npos ? end_line + 5
                                                            : input.size();
    main_file = input.substr(0, end);
    raw = input.substr(end);
    name = cihx != std::string::npos ? "fuzz.cihx" : "fuzz.cih";
  }
  RecordingOptions options;
  options.open_file = [&](const std::filesystem::path& p) -> std::unique_ptr<ByteFile> {
    return std::make_unique<MemoryFile>(p.extension() == ".mraw" ? raw : main_file);
  };
  modalab::fuzz::read_or_clear_error([&] {
    try {
      auto source = name == "fuzz.cine" ? detail::open_cine(name, options)
                                        : detail::open_photron(name, options);
      Frame f;
      for (int k = 0; k < 64 && source->next(f); ++k) {
      }
    } catch (const std::out_of_range& e) {
      throw std::invalid_argument(e.what());
    }
  });
  return 0;
}
