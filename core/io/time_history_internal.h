// Helpers shared by the time-history readers and writers; not part of the public API.
#pragma once

#include <charconv>
#include <string>
#include <string_view>

#include "core/data/run.h"

namespace modalab::core::io::internal {

// The SI unit a channel of `kind` is stored in when a file does not say.
inline std::string default_unit(core::data::ChannelKind kind) {
  using K = core::data::ChannelKind;
  switch (kind) {
    case K::kAcceleration:
      return "m/s^2";
    case K::kForce:
      return "N";
    case K::kEncoderAngle:
      return "rad";
    case K::kTachoSpeed:
      return "rpm";
    case K::kTorque:
      return "N*m";
    case K::kDisplacement:
      return "m";
    case K::kVelocity:
      return "m/s";
  }
  return "";
}

// Shortest text that reads back to the same value.
template <typename T>
std::string shortest(T v) {
  char buf[64];
  auto [p, ec] = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, p);
}

}  // namespace modalab::core::io::internal
