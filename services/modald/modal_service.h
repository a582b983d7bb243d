// modalab-modald's work: fit requests (kind "fit") for stored runs, answered with the `fit`
// JSON of CONTRACT.md (core::modal::fit_result_json) plus "result_id" (the stored result) and
// "run_id". `modalab fit FILE` runs the same fit_request() in process.
//
// Request body: {"run_id": "r17", "method": "polymax"|"ssi"|"era", "band_hz": [f1, f2]?,
// "orders": [n1, n2]?, "channels": [...]?, "start_s"?, "duration_s"?, "segment_length"?,
// "block_rows"?, "frequencies_hz": [...]?, "test_kind"? (overrides the run's), "include_frfs":
// bool?}.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "core/io/time_history.h"
#include "core/modal/fit.h"
#include "services/common/run_reader.h"

namespace modalab::services {

class Participant;  // services/common/dds.h (for .cc files only)

class RequestServer;

// The options of a fit request body; throws std::invalid_argument naming the key.
core::modal::FitOptions fit_options_from_json(const nlohmann::json& body);

// Fits the run `samples` streams (core::modal::fit_modes) and returns the result JSON
// (with the FRFs when include_frfs). Throws std::invalid_argument for a bad request (the
// message names run, field, value).
nlohmann::json fit_request(core::io::SampleSource& samples, const core::modal::FitOptions& options,
                           const std::string& run, bool include_frfs,
                           const core::modal::FitProgress& progress = {});

using ModalServiceOptions = AnalysisServiceOptions;

class ModalService {
 public:
  using Options = ModalServiceOptions;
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
