// What an input may make modalab allocate (issue 15). Files from other tools and DDS
// samples and requests from other hosts are untrusted: a count they declare (points in a
// UFF header, columns of a CSV file, channels of a run, values of a block, the bytes of a
// request) is checked against these before anything is allocated for it, and refused
// with a message that names the field, the value and the limit.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>

namespace modalab::core::data {

// Channels of one run, one CSV file or the functions of one UFF file: a 128 x 64 camera
// grid in two directions stays well inside.
inline constexpr size_t kMaxChannels = 16384;
// Samples of one channel (one UFF 58 function, one CSV column): 2^28, 87 minutes at
// 51.2 kHz, 1 GiB of float32.
inline constexpr size_t kMaxPointsPerChannel = size_t(1) << 28;
// Values (channels x samples) of one SampleBlock: 2^26 float32, 256 MiB.
inline constexpr size_t kMaxBlockValues = size_t(1) << 26;
// The body of one service request (JSON): 64 MiB.
inline constexpr size_t kMaxRequestBytes = size_t(64) << 20;
// Identifiers and names: run and request ids, channel names, sources.
inline constexpr size_t kMaxNameBytes = 1024;
// Requests one service instance holds queued; more are answered "busy".
inline constexpr size_t kMaxQueuedRequests = 256;
// Order (states) of one actuator or sensor channel model: a real one has a handful; its
// stability check is an eigenvalue problem of that order per channel (a fuzz input of
// thousands of coefficients took over 10 s).
inline constexpr size_t kMaxChannelModelOrder = 64;

// Pixels of one camera frame: 2^26 (8192 x 8192; high-speed cameras record at most a few
// megapixels), 256 MiB as float.
inline constexpr size_t kMaxFramePixels = size_t(1) << 26;
// "VALUE[ UNIT], more than the limit of LIMIT (core/data/limits.h)": the end of the
// message, e.g. over_limit(16385, kMaxChannels, "channels").
inline std::string over_limit(size_t value, size_t limit, const std::string& unit = "") {
  return std::to_string(value) + (unit.empty() ? "" : " " + unit) + ", more than the limit of " +
         std::to_string(limit) + " (core/data/limits.h)";
}

// Throws std::invalid_argument "WHAT is VALUE, more than the limit of LIMIT ..." when
// value > limit; `what` names the file or sample and the field.
inline void check_limit(const std::string& what, size_t value, size_t limit) {
  if (value > limit) throw std::invalid_argument(what + " is " + over_limit(value, limit));
}

}  // namespace modalab::core::data
