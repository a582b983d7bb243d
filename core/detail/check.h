// Small helpers core's numeric code shares for its error messages and stage timings
// (numbers: core/detail/format.h)
// (internal to core; not part of the public API).
#pragma once

#include <chrono>
#include <stdexcept>
#include <string>

#include "core/detail/format.h"

namespace modalab::core::detail {

inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace modalab::core::detail

// Throws std::invalid_argument(message) unless ok. The message is built only on failure:
// these checks run per line and per FRF in hot loops.
#define MODALAB_REQUIRE(ok, message)                 \
  do {                                               \
    if (!(ok)) throw std::invalid_argument(message); \
  } while (0)
