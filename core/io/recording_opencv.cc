// The recordings OpenCV decodes: image sequences (PNG/TIFF, read through ByteFile and
// decoded in memory, so tests inject faults), video files and live cameras (VideoCapture).
// OpenCV's headers stay in this file.
#include <algorithm>
#include <cstdio>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <stdexcept>

#include "core/data/limits.h"
#include "core/detail/format.h"
#include "core/io/recording.h"
#include "core/io/recording_internal.h"

namespace modalab::core::io {

namespace {

using core::detail::lower;

// Gray float pixels of `image` (8 or 16-bit, 1, 3 or 4 channels) into `frame`.
void to_frame(const cv::Mat& image, Frame& frame) {
  cv::Mat gray = image;
  if (image.channels() == 3)
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 4)
    cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  frame.width = gray.cols;
  frame.height = gray.rows;
  frame.pixels.resize(static_cast<std::size_t>(gray.cols) * gray.rows);
  cv::Mat out(gray.rows, gray.cols, CV_32F, frame.pixels.data());
  gray.convertTo(out, CV_32F);
}

// One image file read through ByteFile and decoded in memory; throws std::invalid_argument
// with the reason alone (the caller names the file and frame).
cv::Mat read_image(const std::string& file, const RecordingOptions& options) {
  std::unique_ptr<ByteFile> bytes;
  try {
    bytes = options.open_file ? options.open_file(file) : open_byte_file(file);
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();  // "FILE: cannot open: REASON"
    throw std::invalid_argument(what.rfind(file + ": ", 0) == 0 ? what.substr(file.size() + 2)
                                                                : what);
  }
  std::vector<uchar> content(bytes->size());
  std::string reason;
  if (!content.empty() &&
      !bytes->read_at(0, content.size(), reinterpret_cast<char*>(content.data()), reason))
    throw std::invalid_argument("cannot read: " + reason);
  cv::Mat image = cv::imdecode(content, cv::IMREAD_UNCHANGED);
  if (image.empty())
    throw std::invalid_argument("not an image OpenCV decodes (damaged or not PNG/TIFF)");
  return image;
}

class ImageSequenceSource : public detail::IndexedFrameSource {
 public:
  ImageSequenceSource(RecordingInfo info, std::vector<std::string> files, RecordingOptions options,
                      int depth)
      : IndexedFrameSource(std::move(info)),
        files_(std::move(files)),
        options_(std::move(options)),
        depth_(depth) {}
  bool next(Frame& frame) override {
    if (next_ >= info_.frame_count) return false;
    const std::string& file = files_[static_cast<std::size_t>(next_)];
    auto fail = [&](const std::string& why) {
      return std::runtime_error(file + ": frame " + std::to_string(next_) + ": " + why);
    };
    cv::Mat image;
    try {
      image = read_image(file, options_);
    } catch (const std::invalid_argument& e) {
      throw fail(e.what());
    }
    if (image.cols != info_.width || image.rows != info_.height)
      throw fail("size " + std::to_string(image.cols) + " x " + std::to_string(image.rows) +
                 " differs from the first image's " + std::to_string(info_.width) + " x " +
                 std::to_string(info_.height));
    if (image.depth() != depth_)
      throw fail("bit depth differs from the first image's " + std::to_string(info_.stored_bits));
    to_frame(image, frame);
    frame.index = next_++;
    return true;
  }

 private:
  std::vector<std::string> files_;
  RecordingOptions options_;
  int depth_;
};

class CaptureSource : public detail::IndexedFrameSource {
 public:
  CaptureSource(RecordingInfo info, std::unique_ptr<cv::VideoCapture> capture)
      : IndexedFrameSource(std::move(info)), capture_(std::move(capture)) {}
  void seek(std::int64_t index) override {
    if (info_.format == RecordingFormat::kLiveCamera)
      throw std::logic_error(info_.source + ": a live camera cannot seek");
    IndexedFrameSource::seek(index);
    capture_->set(cv::CAP_PROP_POS_FRAMES, static_cast<double>(index));
  }
  bool next(Frame& frame) override {
    if (!capture_->read(image_) || image_.empty()) return false;
    if (image_.cols != info_.width || image_.rows != info_.height)
      throw std::runtime_error(info_.source + ": frame " + std::to_string(next_) + ": size " +
                               std::to_string(image_.cols) + " x " + std::to_string(image_.rows) +
                               " differs from the stream's " + std::to_string(info_.width) + " x " +
                               std::to_string(info_.height));
    to_frame(image_, frame);
    frame.index = next_++;
    return true;
  }

 private:
  std::unique_ptr<cv::VideoCapture> capture_;
  cv::Mat image_;
};

bool is_image_file(const std::filesystem::path& p) {
  const std::string ext = lower(p.extension().string());
  return ext == ".png" || ext == ".tif" || ext == ".tiff";
}

std::string pattern_file(const std::string& pattern, long index) {
  std::vector<char> buffer(pattern.size() + 64);
  const int n = std::snprintf(buffer.data(), buffer.size(), pattern.c_str(), index);
  if (n < 0 || static_cast<std::size_t>(n) >= buffer.size())
    throw std::invalid_argument(
        pattern + ": not a printf pattern with one integer field (e.g. frame_%05d.png)");
  return buffer.data();
}

}  // namespace

namespace detail {

std::unique_ptr<FrameSource> open_image_sequence(const std::string& source,
                                                 const RecordingOptions& options) {
  std::vector<std::string> files;
  if (source.find('%') != std::string::npos) {
    // One integer conversion and nothing else: the pattern goes to snprintf.
    const std::size_t pct = source.find('%');
    const std::size_t conv = source.find_first_not_of("0123456789", pct + 1);
    if (conv == std::string::npos || (source[conv] != 'd' && source[conv] != 'i') ||
        source.find('%', conv) != std::string::npos)
      throw std::invalid_argument(
          source + ": not a printf pattern with one integer field (e.g. frame_%05d.png)");
    const std::string pattern = source.substr(0, conv) + "l" + source.substr(conv);
    long first = 0;
    if (!std::filesystem::exists(pattern_file(pattern, 0))) first = 1;
    for (long k = first; std::filesystem::exists(pattern_file(pattern, k)); ++k)
      files.push_back(pattern_file(pattern, k));
    if (files.empty())
      throw std::invalid_argument(source + ": no file matches the pattern at index 0 or 1 (" +
                                  pattern_file(pattern, 0) + ")");
  } else {
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(source, ec))
      if (entry.is_regular_file() && is_image_file(entry.path()))
        files.push_back(entry.path().string());
    if (ec) throw std::invalid_argument(source + ": cannot list the folder: " + ec.message());
    std::sort(files.begin(), files.end());
    if (files.empty())
      throw std::invalid_argument(source + ": the folder holds no PNG or TIFF files");
  }
  if (!(options.fps > 0))
    throw std::invalid_argument(source + ": an image sequence has no frame rate: give --fps");

  // The first image fixes size and depth.
  cv::Mat image;
  try {
    image = read_image(files.front(), options);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(files.front() + ": " + e.what());
  }
  if (image.depth() != CV_8U && image.depth() != CV_16U)
    throw std::invalid_argument(files.front() +
                                ": unsupported bit depth (8 or 16-bit integer images are read)");

  RecordingInfo info;
  info.source = source;
  info.format = RecordingFormat::kImageSequence;
  info.width = image.cols;
  info.height = image.rows;
  info.stored_bits = info.effective_bits = image.depth() == CV_8U ? 8 : 16;
  info.frame_rate_hz = info.record_rate_hz = options.fps;
  info.frame_count = static_cast<std::int64_t>(files.size());
  if (image.channels() > 1) info.notes.push_back("colour images converted to gray");
  return std::make_unique<ImageSequenceSource>(std::move(info), std::move(files), options,
                                               image.depth());
}

std::unique_ptr<FrameSource> open_video_file(const std::string& path,
                                             const RecordingOptions& options) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec))
    throw std::invalid_argument(path + ": cannot open: No such file or directory");
  auto capture = std::make_unique<cv::VideoCapture>(path, cv::CAP_FFMPEG);
  if (!capture->isOpened())
    throw std::invalid_argument(path +
                                ": not a recording modalab reads (a .cih/.cihx, .cine, an image "
                                "pattern or folder, or a video file FFmpeg decodes)");
  RecordingInfo info;
  info.source = path;
  info.format = RecordingFormat::kVideoFile;
  info.width = static_cast<int>(capture->get(cv::CAP_PROP_FRAME_WIDTH));
  info.height = static_cast<int>(capture->get(cv::CAP_PROP_FRAME_HEIGHT));
  info.stored_bits = info.effective_bits = 8;
  const double fps = capture->get(cv::CAP_PROP_FPS);
  info.frame_rate_hz = info.record_rate_hz = options.fps > 0 ? options.fps : fps;
  if (!(info.frame_rate_hz > 0))
    throw std::invalid_argument(path + ": the video states no frame rate: give --fps");
  const double count = capture->get(cv::CAP_PROP_FRAME_COUNT);
  info.frame_count = count > 0 ? static_cast<std::int64_t>(count) : -1;
  data::check_limit(path + ": frame size (" + std::to_string(info.width) + " x " +
                        std::to_string(info.height) + ")",
                    static_cast<std::size_t>(std::max(0, info.width)) * std::max(0, info.height),
                    data::kMaxFramePixels);
  info.notes.push_back("intensities as the video decoder gives them (lossy codecs alter them)");
  return std::make_unique<CaptureSource>(std::move(info), std::move(capture));
}

}  // namespace detail

std::unique_ptr<FrameSource> open_camera(int device, const RecordingOptions& options) {
  options.validate();
  const std::string name = "camera " + std::to_string(device);
  if (device < 0) throw std::invalid_argument(name + ": the device index must be 0 or more");
  auto capture = std::make_unique<cv::VideoCapture>(device);
  if (!capture->isOpened())
    throw std::invalid_argument(name + " cannot be opened (no such video device)");
  RecordingInfo info;
  info.source = name;
  info.format = RecordingFormat::kLiveCamera;
  info.width = static_cast<int>(capture->get(cv::CAP_PROP_FRAME_WIDTH));
  info.height = static_cast<int>(capture->get(cv::CAP_PROP_FRAME_HEIGHT));
  info.stored_bits = info.effective_bits = 8;
  info.frame_rate_hz = info.record_rate_hz =
      options.fps > 0 ? options.fps : capture->get(cv::CAP_PROP_FPS);
  if (!(info.frame_rate_hz > 0))
    throw std::invalid_argument(name + ": the driver states no frame rate: give --fps");
  return std::make_unique<CaptureSource>(std::move(info), std::move(capture));
}

}  // namespace modalab::core::io
