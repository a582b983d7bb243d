// Mode shapes of a camera run drawn over its reference frame: `modalab fit run:ID --plot DIR`
// for runs that `modalab-acquire video` recorded, and the demo's camera step.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/data/run.h"

namespace modalab::clients {

struct CameraGeometry {
  std::vector<std::pair<double, double>> points;  // by node (point 1 first), reference position px
  std::string recording;                          // the recording the run was tracked from
  std::int64_t first_frame = 0;                   // its reference frame
};

// The points of a camera run, from its channel names ("p3+Y @ 105,30", docs/formats.md) and
// the recording named in its description; nullopt when the run is not a camera run.
std::optional<CameraGeometry> camera_geometry(const core::data::RunSpec& run);

// One PNG per mode, DIR/PREFIXcamera-mode-K.png: the reference frame (read from the
// recording when it is on this machine, else a grey canvas the size of the points' extent),
// the points, and each mode's shape (rotated to its largest component, real part),
// magnified to be seen, as arrows and a deformed line. Returns the files written; throws
// std::runtime_error naming a file that cannot be written.
std::vector<std::string> write_camera_mode_plots(const nlohmann::json& report,
                                                 const CameraGeometry& geometry,
                                                 const std::string& dir, const std::string& prefix);

// One period of `mode` (the fit JSON's form: "frequency_hz", "shape": [{node, direction,
// re, im}]) over the reference frame, magnified so that the point moving most moves
// `magnify_px` pixels, at 32 phases (core/video/magnify.h). Writes an MP4 (`format` "mp4", 30
// frames/s, looping the period 4 times) or the 32 frames as FILE-NN.png ("png"). Throws
// std::invalid_argument when the recording cannot be read or the mode has no shape at the
// points, std::runtime_error naming a file that cannot be written.
void write_mode_animation(const nlohmann::json& mode, const CameraGeometry& geometry,
                          double magnify_px, const std::string& file, const std::string& format);

}  // namespace modalab::clients
