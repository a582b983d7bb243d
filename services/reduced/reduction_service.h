// modalab-reduced's work: model-reduction requests (kind "reduce", body {"model": the
// state-space JSON of CONTRACT.md | "modes" | "frfs" | "fit": "fit-N", "order"?, ...; see
// core::reduction::reduce_request_body}) answered with the `reduce` JSON of CONTRACT.md by
// core::reduction::reduce_model, which `modalab reduce` runs in process, also on test data:
// UFF 55 modes plus an actuator and a sensor DOF (a modal model), or UFF 58 FRFs (indices
// from the resonances only; no exact model). A "fit" is read from the service's store.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

namespace modalab::services {

class Participant;  // services/common/dds.h (for .cc files only)

class RequestServer;

// What modalab-reduced is started with: run_analysis_service fills `store` from --store,
// where stored fit results ("fit-N", as modalab-modald stores them) are read (read-only).
struct ReductionServiceOptions {
  std::string store;
};

class ReductionService {
 public:
  using Options = ReductionServiceOptions;
  ReductionService(Participant& participant, const ReductionServiceOptions& options);
  ~ReductionService();
  uint64_t served() const;
  std::string status_json() const;  // RequestServer::status_json

 private:
  std::unique_ptr<RequestServer> server_;
};

}  // namespace modalab::services
