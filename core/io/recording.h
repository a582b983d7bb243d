// Camera recordings read frame by frame: Photron .cih/.cihx + .mraw, Phantom .cine, image
// sequences (PNG/TIFF, 8/16 bit), video files OpenCV opens, and live cameras. A reader never
// holds more than one frame: a 20 GB recording streams through in constant memory.
//
// Every reader gives frames as single-channel float images of the stored intensity values
// (0..2^bits - 1, no scaling), row-major, x to the right and y downward, pixel (0, 0) the
// top-left one. The formats and what each reader does not support are in docs/formats.md
// ("Camera recordings").
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace modalab::core::io {

// Random-access reads of one file: the only way the camera readers touch a file, so tests
// inject short reads and I/O errors (LevelDB's Env idea, reduced to what the readers use).
class ByteFile {
 public:
  virtual ~ByteFile() = default;
  virtual std::uint64_t size() const = 0;
  // Reads exactly `n` bytes at `offset` into `out`; false with `reason` when it cannot
  // (end of file: "only K of N bytes at offset O"; the system's reason otherwise).
  virtual bool read_at(std::uint64_t offset, std::size_t n, char* out, std::string& reason) = 0;
};
// Opens `path`; throws std::invalid_argument "PATH: cannot open: REASON".
using ByteFileOpener = std::function<std::unique_ptr<ByteFile>(const std::filesystem::path&)>;
std::unique_ptr<ByteFile> open_byte_file(const std::filesystem::path& path);

enum class RecordingFormat { kPhotronMraw, kPhantomCine, kImageSequence, kVideoFile, kLiveCamera };
const char* to_string(RecordingFormat format);  // "photron-mraw", "phantom-cine", ...

struct RecordingInfo {
  std::string source;  // the path, pattern or "camera N" as given
  RecordingFormat format = RecordingFormat::kVideoFile;
  std::string camera;         // the header's camera type, "" when the format has none
  int width = 0, height = 0;  // pixels
  int stored_bits = 0;        // bits per pixel as stored: 8, 10, 12 or 16
  int effective_bits = 0;  // significant bits of each value (a 16-bit mraw of a 12-bit sensor: 12)
  // Rate of the frames in the file, Hz: the camera's record rate / save step for Photron,
  // the header's for cine, the container's or --fps otherwise.
  double frame_rate_hz = 0;
  double record_rate_hz = 0;      // camera rate, Hz (= frame_rate_hz when not recorded)
  int save_step = 1;              // every save_step-th recorded frame is in the file
  std::int64_t frame_count = -1;  // -1: a live camera, unknown
  double mm_per_px = 0;           // the header's scale; 0 when it has none
  // What the reader read but did not apply, for the user ("10-bit packed codes are the
  // camera's companded values, tracked as stored").
  std::vector<std::string> notes;
};

struct Frame {
  int width = 0, height = 0;
  std::int64_t index = 0;     // 0-based frame number in the recording
  std::vector<float> pixels;  // height rows of width values
  float at(int x, int y) const { return pixels[static_cast<std::size_t>(y) * width + x]; }
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual const RecordingInfo& info() const = 0;
  // The next frame into `frame` (its buffer reused); false after the last. Throws
  // std::runtime_error "SOURCE: frame K: REASON" on damaged or missing data.
  virtual bool next(Frame& frame) = 0;
  // Positions the next call of next() at frame `index` (0-based). Throws std::out_of_range
  // beyond the end, std::logic_error for a live camera.
  virtual void seek(std::int64_t index) = 0;
};

struct RecordingOptions {
  // Frame rate, Hz: required for image sequences; overrides a video file's; 0 otherwise.
  double fps = 0;
  // File access (tests inject faults); empty: open_byte_file.
  ByteFileOpener open_file;
  void validate() const;  // throws std::invalid_argument naming fps
};

// Opens a recording by what `source` is: *.cih / *.cihx (the .mraw beside it, same stem),
// *.cine, a printf pattern ("png/frame_%05d.png", first index 0 or 1) or a folder of
// PNG/TIFF files in name order, else any file OpenCV's VideoCapture opens. Throws
// std::invalid_argument "SOURCE: FIELD ..." naming the header field that is missing,
// unsupported or disagrees with the data's size.
std::unique_ptr<FrameSource> open_recording(const std::string& source,
                                            const RecordingOptions& options = {});
// A live camera (OpenCV device index). Frames are converted to gray; frame_rate_hz is the
// driver's unless options.fps. Throws std::invalid_argument "camera N cannot be opened".
std::unique_ptr<FrameSource> open_camera(int device, const RecordingOptions& options = {});

}  // namespace modalab::core::io
