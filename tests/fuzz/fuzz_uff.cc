// libFuzzer harness: the UFF reader (ASCII and binary, every dataset type it reads) and
// the time-history view of its functions. A clear error (std::invalid_argument,
// std::runtime_error: UffError and the checks of the conversion) is the right answer to
// a bad file; anything else (a crash, a sanitizer report, another exception, a hang) is a
// finding.
#include "core/io/time_history.h"
#include "core/io/uff.h"
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  modalab::fuzz::InputFile in(data, size, ".uff");
  modalab::fuzz::read_or_clear_error([&] { modalab::core::io::read_uff(in.path()); });
  modalab::fuzz::read_or_clear_error([&] { modalab::core::io::read_uff_time_history(in.path()); });
  return 0;
}
