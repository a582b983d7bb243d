#include "core/modal/test_file.h"

#include <algorithm>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>

#include "core/detail/format.h"
#include "core/io/uff.h"
#include "core/modal/uff_modes.h"

namespace modalab::core::modal {

const char* to_string(TestFile::Kind kind) {
  switch (kind) {
    case TestFile::Kind::kModes:
      return "modes";
    case TestFile::Kind::kFrfs:
      return "FRFs";
    case TestFile::Kind::kTimeHistory:
      return "time history";
  }
  return "?";
}

TestFile load_test_file(const std::filesystem::path& file,
                        std::initializer_list<TestFile::Kind> accepted) {
  using Kind = TestFile::Kind;
  if (accepted.size() == 0) throw std::invalid_argument("load_test_file: no kind of file accepted");
  const auto accepts = [&](Kind k) {
    return std::find(accepted.begin(), accepted.end(), k) != accepted.end();
  };
  TestFile out;
  out.path = file;
  if (detail::lower(file.extension().string()) == ".csv") {
    if (!accepts(Kind::kTimeHistory)) {
      std::string needed;
      for (Kind k : {Kind::kModes, Kind::kFrfs})
        if (accepts(k)) needed += std::string(needed.empty() ? "" : " or ") + to_string(k);
      throw std::invalid_argument(file.string() + ": a CSV file is a time history; " + needed +
                                  " are needed here (a universal file)");
    }
    out.kind = Kind::kTimeHistory;
    out.time_history = io::read_csv_time_history(file);
    return out;
  }
  const io::UffFile uff = io::read_uff(file);
  const bool has_frfs = std::any_of(uff.functions.begin(), uff.functions.end(),
                                    [](const io::UffFunction& f) { return f.function_type == 4; });
  const bool has_time = std::any_of(uff.functions.begin(), uff.functions.end(),
                                    [](const io::UffFunction& f) { return f.function_type == 1; });
  std::optional<Kind> kind;
  for (Kind k : {Kind::kModes, Kind::kFrfs, Kind::kTimeHistory})
    if (!kind && accepts(k) &&
        ((k == Kind::kModes && !uff.modes.empty()) || (k == Kind::kFrfs && has_frfs) ||
         (k == Kind::kTimeHistory && (has_time || accepted.size() == 1))))
      kind = k;
  if (!kind && accepted.size() == 1) kind = *accepted.begin();  // its reader says what is missing
  if (!kind) {
    std::string needed, types;
    for (Kind k : {Kind::kModes, Kind::kFrfs, Kind::kTimeHistory})
      if (accepts(k))
        needed += std::string(needed.empty() ? "datasets " : " or ") +
                  (k == Kind::kModes  ? "55 (modes)"
                   : k == Kind::kFrfs ? "58 with function type 4 (FRFs)"
                                      : "58 with function type 1 (a time history)");
    std::set<int> present;  // each type once: a file may hold thousands of records
    for (const io::UffFunction& f : uff.functions) present.insert(f.function_type);
    for (int t : present) types += " " + std::to_string(t);
    throw std::invalid_argument(
        file.string() + ": a universal file with " + needed + " is needed; this one has " +
        (accepted.size() == 2 ? "neither" : "none") +
        (types.empty() ? " (no dataset 58 at all)" : " (function types present:" + types + ")"));
  }
  io::require_si_units(uff, file);  // before any value is used
  out.kind = *kind;
  switch (*kind) {
    case Kind::kModes:
      out.modes = modal_model_from_uff(uff, file);
      break;
    case Kind::kFrfs:
      out.frfs = signal::frf_set_from_uff(uff, file);
      break;
    case Kind::kTimeHistory:
      out.time_history = io::time_history_from_uff(uff, file);
      break;
  }
  return out;
}

}  // namespace modalab::core::modal
