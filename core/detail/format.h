// Numbers as core's messages print them, one way for all of core (internal; not part of
// the public API): `significant` digits in the shortest of fixed and exponent form, as
// printf's %g does: 0.001, 1e+06, 12.5.
#pragma once

#include <cctype>
#include <cstdio>
#include <string>
#include <string_view>

namespace modalab::core::detail {

inline std::string number(double v, int significant = 6) {
  char b[40];
  std::snprintf(b, sizeof b, "%.*g", significant, v);
  return b;
}

// The common cases: 6 significant digits; 10 for a value the caller gave, so that it reads
// back as given (a sample rate, a band limit: 51200, 0.0001953125).
inline std::string num(double v) { return number(v); }
inline std::string precise(double v) { return number(v, 10); }

// `s` in lower case (ASCII): file extensions, header words, case-insensitive keywords.
inline std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

}  // namespace modalab::core::detail
