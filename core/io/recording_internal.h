// Between recording.cc (dispatch, Photron, Phantom) and recording_opencv.cc (image
// sequences, video files, cameras): only the factory functions.
#pragma once

#include <memory>
#include <string>

#include "core/io/recording.h"

namespace modalab::core::io::detail {

// Throws std::out_of_range "SOURCE: frame K is beyond the N frames" unless 0 <= index <=
// frame_count (index == frame_count: the end, next() gives false); a count of -1 is unknown.
void check_seek(const RecordingInfo& info, std::int64_t index);

std::unique_ptr<FrameSource> open_photron(const std::string& header, const RecordingOptions& options);
std::unique_ptr<FrameSource> open_cine(const std::string& path, const RecordingOptions& options);
std::unique_ptr<FrameSource> open_image_sequence(const std::string& source,
                                                 const RecordingOptions& options);
std::unique_ptr<FrameSource> open_video_file(const std::string& path, const RecordingOptions& options);

}  // namespace modalab::core::io::detail
