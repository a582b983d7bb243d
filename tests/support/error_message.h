// The message a refused input gives the user: tests check it names the file, field or value.
#pragma once

#include <stdexcept>
#include <string>

namespace modalab::test {

// The message of the E (std::invalid_argument unless told) that f() throws, or
// "no exception" when it throws none (an E of another type propagates and fails the test).
template <class E = std::invalid_argument, class F>
std::string error_message(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  return "no exception";
}

}  // namespace modalab::test
