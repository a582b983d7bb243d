// libFuzzer harness: the CSV time-history reader. CsvError (std::invalid_argument) is the
// right answer to a bad file; anything else is a finding.
#include "core/io/time_history.h"
#include "fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  modalab::fuzz::InputFile in(data, size, ".csv");
  modalab::fuzz::read_or_clear_error([&] { modalab::core::io::read_csv_time_history(in.path()); });
  return 0;
}
