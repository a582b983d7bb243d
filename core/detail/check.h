// Small helpers core's numeric code shares for its error messages and stage timings
// (internal to core; not part of the public API).
#pragma once

#include <chrono>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace modalab::core::detail {

// A number as "%g" prints it, for messages: 0.001, 1e+06, 12.5.
inline std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

// A number to 10 significant digits, for messages that quote a value the caller gave
// (a sample rate, a band limit): 51200, 0.0001953125.
inline std::string precise(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.10g", v);
  return b;
}

inline double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace modalab::core::detail

// Throws std::invalid_argument(message) unless ok. The message is built only on failure:
// these checks run per line and per FRF in hot loops.
#define MODALAB_REQUIRE(ok, message)                   \
  do {                                                 \
    if (!(ok)) throw std::invalid_argument(message);   \
  } while (0)
