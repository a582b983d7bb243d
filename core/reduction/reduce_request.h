// The reduce request: what modalab-reduced takes over DDS (kind "reduce") and `modalab
// reduce` sends or answers in process, as one struct; its JSON body both ways; and its
// answer, the `reduce` JSON of CONTRACT.md by reduce() (reduce.h). docs/reduction.md.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "core/reduction/reduce.h"

namespace modalab::core::reduction {

struct ReduceRequest {
  std::string model_json;  // {"A", "B", "C", "D"?, "inputs"?, "outputs"?, "states"?}
  // When model_json is empty: a file holding that JSON, or a universal file with datasets
  // 55 (modes: needs actuator and sensor) or 58 with function type 4 (FRFs).
  std::string model_file;
  // Or a modal model as the `fit` JSON's modes ({"modes": [...]}, core::modal::
  // modal_model_from_json): a stored fit, or UFF 55 modes parsed by the client (--remote).
  // modes_source names it in errors (the file name, or "fit-3").
  std::string modes_json, modes_source;
  // Or measured FRFs as core::signal::frf_set_to_json writes them (UFF 58 parsed by the
  // client for --remote); frfs_source names them ("uff58").
  std::string frfs_json, frfs_source;
  // A stored result "fit-N" of modalab-modald (the result says "source": "fit",
  // "fit_result": "fit-N"): alone, read by the service from its store (ReductionService fills
  // modes_json from it); with modes_json, those are its modes, found by the client wherever
  // the fit is stored (`modalab reduce fit:N`).
  std::string fit_result;
  int order = -1;                   // states to keep; -1: from tolerance
  double tolerance = 0;             // a-priori H∞ bound when order < 0
  std::string method = "balanced";  // balanced | balancing-free | cost | modal
  // UFF 55 modes: the force input and the sensor DOF ("NODE:DIR", e.g. "12:+Z") and what
  // the sensor measures (displacement | velocity | acceleration).
  std::string actuator, sensor, output = "displacement";
  // UFF 58 FRFs: resonance search band (Hz; {0, 0}: whole grid).
  double band_hz[2] = {0, 0};
  // Actuator and sensor dynamics (core/reduction/channel_dynamics.h): the JSON text of a
  // channel model file ({"num", "den"}, {"A", "B", "C", "D"} or {"channels": [...]});
  // empty: none. The names say where they came from in errors.
  std::string actuator_model_json, sensor_model_json;
  std::string actuator_model_name = "--actuator-model", sensor_model_name = "--sensor-model";
  // Add "frequency_response": {"frequency_hz", "full", "reduced"}: σ_max of G and of the
  // reduced model on response_points log-spaced frequencies (UFF 58: "measured" instead).
  bool include_response = false;
  int response_points = 200;
  void validate() const;  // throws std::invalid_argument naming the field
};

// The request body modalab-reduced takes ({"model" | "modes" | "frfs" | "fit", "order",
// "tolerance", "method", "actuator", "sensor", "output", "band_hz", "actuator_model",
// "sensor_model", "include_response", ...}; docs/reduction.md), and back. model_file is not
// sent (the client parses files). from_body throws std::invalid_argument naming the key.
nlohmann::json reduce_request_body(const ReduceRequest& request);
ReduceRequest reduce_request_from_body(const nlohmann::json& body, const std::string& where);

// The request parsed once into core::reduction's typed call: its options (method and
// output names checked, channel models parsed and validated) and its input (the JSON it
// carries, or model_file read by read_reduction_input). Both throw
// std::invalid_argument naming the field, and reduction_input core::io::UffError for an
// unreadable universal file.
ReductionOptions reduction_options(const ReduceRequest& request);
ReductionInput reduction_input(const ReduceRequest& request, const std::string& where);

// reduce of the request, as the `reduce` JSON text of CONTRACT.md. Throws
// what the three calls throw (a bad model: non-square A, a dimension mismatch, NaN, an
// order the model cannot have, a mode without modal mass, an actuator/sensor DOF not in
// the modes, a UFF file with neither modes nor FRFs, a bad actuator/sensor channel model).
std::string reduce_model(const ReduceRequest& request, const std::string& where);

}  // namespace modalab::core::reduction
