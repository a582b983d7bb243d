// modalab-modald's work: fit requests (kind "fit") for stored runs, answered with the `fit`
// JSON of CONTRACT.md (core::modal::fit_result_json) plus "result_id" (the stored result) and
// "run_id". The body is read by core::modal::fit_options_from_json; `modalab fit FILE` runs
// the same core::modal::fit_modes in process.
//
// Request body: {"run_id": "r17", "method": "polymax"|"ssi"|"era", "band_hz": [f1, f2]?,
// "orders": [n1, n2]?, "channels": [...]?, "start_s"?, "duration_s"?, "segment_length"?,
// "block_rows"?, "frequencies_hz": [...]?, "test_kind"? (overrides the run's), "include_frfs":
// bool?}.
//
// Every instance also answers the lookup "read_result" (services/common/result_finder.h) for
// its store: `modalab reduce fit:N` finds a fit whichever analysis host stored it.
#pragma once

#include <memory>
#include <string>

#include "services/common/run_reader.h"

namespace modalab::services {

class Participant;  // services/common/dds.h (for .cc files only)

class RequestServer;

using ModalServiceOptions = AnalysisServiceOptions;

class ModalService {
 public:
  using Options = ModalServiceOptions;
  static constexpr const char* kService = "modal";  // its topics: modalab/modal/...
  ModalService(Participant& participant, const ModalServiceOptions& options);
  ~ModalService();
  uint64_t served() const;
  std::string status_json() const;  // RequestServer::status_json

 private:
  struct State;
  std::unique_ptr<State> state_;
  std::unique_ptr<RequestServer> server_;
};

}  // namespace modalab::services
