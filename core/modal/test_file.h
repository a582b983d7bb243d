// One reader of a lab's test files for every CLI path and service: what the file holds
// decides what it is, not its name. It sits in core/modal because that is the lowest layer
// that knows all three kinds (core/io reads the formats; core/signal's FrfSet and
// core/modal's ModalModel are what they become).
#pragma once

#include <filesystem>
#include <initializer_list>

#include "core/io/time_history.h"
#include "core/modal/modal_model.h"
#include "core/signal/frf_set.h"

namespace modalab::core::modal {

struct TestFile {
  enum class Kind {
    kModes,        // UFF 55 (real or complex modes)
    kFrfs,         // UFF 58/58b with function type 4
    kTimeHistory,  // UFF 58/58b time responses, or CSV (".csv", any case)
  };
  Kind kind = Kind::kTimeHistory;
  std::filesystem::path path;
  ModalModel modes;              // when kind == kModes
  signal::FrfSet frfs;           // when kind == kFrfs
  io::TimeHistory time_history;  // when kind == kTimeHistory
};
const char* to_string(TestFile::Kind kind);  // "modes", "FRFs", "time history"

// Reads `file` once and returns the first of `accepted`, in the order modes, FRFs, time
// history, that it holds: a universal file with datasets 55 is modes, with a dataset 58 of
// function type 4 FRFs, with one of function type 1 a time history; a CSV file is a time
// history. Preconditions: `accepted` is not empty. Throws std::invalid_argument
// (io::UffError, io::CsvError) naming the file: unreadable or malformed
// (modal_model_from_uff, frf_set_from_uff, time_history_from_uff say what), or holding
// none of the accepted kinds: with one kind accepted, that reader's own error; with more,
// "<file>: a universal file with datasets 55 (modes) or 58 with function type 4 (FRFs) is
// needed; this one has neither (function types present: 9)".
TestFile load_test_file(const std::filesystem::path& file,
                        std::initializer_list<TestFile::Kind> accepted);

}  // namespace modalab::core::modal
