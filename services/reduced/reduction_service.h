// modalab-reduced's work: model-reduction requests (kind "reduce", body {"model": the
// state-space JSON of CONTRACT.md, "order"?, "tolerance"?, "method"?, "include_response"?})
// answered with the `reduce` JSON of CONTRACT.md. `modalab reduce` runs the same function in
// process, and also on test data: UFF 55 modes plus an actuator and a sensor DOF (a modal
// model), or UFF 58 FRFs (indices from the resonances only; no exact model).
#pragma once

#include <memory>
#include <string>

#include "services/common/dds.h"

namespace modalab::services {

class RequestServer;

struct ReduceRequest {
  std::string model_json;     // {"A", "B", "C", "D"?, "inputs"?, "outputs"?, "states"?}
  // When model_json is empty: a file holding that JSON, or a universal file with datasets
  // 55 (modes: needs actuator and sensor) or 58 with function type 4 (FRFs).
  std::string model_file;
  int order = -1;             // states to keep; -1: from tolerance
  double tolerance = 0;       // a-priori H∞ bound when order < 0
  std::string method = "balanced";  // balanced | balancing-free | cost | modal
  // UFF 55 modes: the force input and the sensor DOF ("NODE:DIR", e.g. "12:+Z") and what
  // the sensor measures (displacement | velocity | acceleration).
  std::string actuator, sensor, output = "displacement";
  // UFF 58 FRFs: resonance search band (Hz; {0, 0}: whole grid).
  double band_hz[2] = {0, 0};
  // Add "frequency_response": {"frequency_hz", "full", "reduced"}: σ_max of G and of the
  // reduced model on response_points log-spaced frequencies (UFF 58: "measured" instead).
  bool include_response = false;
  int response_points = 200;
  void validate() const;      // throws std::invalid_argument naming the field
};

// Throws std::invalid_argument for a bad model (the message says what is wrong: non-square
// A, a dimension mismatch, NaN, an order the model cannot have, a mode without modal mass,
// an actuator/sensor DOF not in the modes, a UFF file with neither modes nor FRFs) and
// core::io::UffError for an unreadable universal file.
std::string reduce_model(const ReduceRequest& request, const std::string& where);

class ReductionService {
 public:
  explicit ReductionService(Participant& participant);
  ~ReductionService();
  uint64_t served() const;

 private:
  std::unique_ptr<RequestServer> server_;
};

}  // namespace modalab::services
