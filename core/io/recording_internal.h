// Between recording.cc (dispatch, Photron, Phantom) and recording_opencv.cc (image
// sequences, video files, cameras): only the factory functions.
#pragma once

#include <memory>
#include <string>
#include <utility>

#include "core/io/recording.h"

namespace modalab::core::io::detail {

// What every reader shares: its info, the index of the frame next() gives, and seek()
// within the recording. Readers implement next(); a live camera's reader extends seek().
class IndexedFrameSource : public FrameSource {
 public:
  explicit IndexedFrameSource(RecordingInfo info) : info_(std::move(info)) {}
  const RecordingInfo& info() const override { return info_; }
  // Throws std::out_of_range "SOURCE: frame K is beyond the N frames" unless 0 <= index <=
  // frame_count (index == frame_count: the end, next() gives false); a count of -1 is unknown.
  void seek(std::int64_t index) override;

 protected:
  RecordingInfo info_;
  std::int64_t next_ = 0;
};

std::unique_ptr<FrameSource> open_photron(const std::string& header,
                                          const RecordingOptions& options);
std::unique_ptr<FrameSource> open_cine(const std::string& path, const RecordingOptions& options);
std::unique_ptr<FrameSource> open_image_sequence(const std::string& source,
                                                 const RecordingOptions& options);
std::unique_ptr<FrameSource> open_video_file(const std::string& path,
                                             const RecordingOptions& options);

}  // namespace modalab::core::io::detail
