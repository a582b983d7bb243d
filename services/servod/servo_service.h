// modalab-servod's work (journal note 2), two request kinds:
//  - "analyse": body the servo spec JSON of CONTRACT.md, answered with the `servo` report
//    (eigenvalues, controllability, observability per output subset, LQR, Kalman/LQG, steps);
//  - "identify": body {"run_id": "j1", "use_encoders": bool?, "max_rounds": n?}, a stored
//    joint run (motor torques, tachometers, roller torques, encoders: the traction-drive
//    rig's channels) read from the service's store or from modalab-ingestd, answered with
//    the identification JSON (identify_joint_json) plus "result_id", the stored result.
// `modalab servo` runs the same functions in process for files.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "core/io/time_history.h"
#include "services/common/run_reader.h"

namespace modalab::services {

class Participant;  // services/common/dds.h (for .cc files only)

class RequestServer;

// Analyses a servo spec text; the one path for the service and `modalab servo`.
// Throws std::invalid_argument for a bad spec (the message names the parameter).
std::string analyse_servo_spec(const std::string& spec_json, const std::string& where);

// Grey-box identification of the traction-drive joint from a joint run
// (core::control::identify_traction_drive). `options` is the request body (keys
// "use_encoders", "max_rounds"; others ignored). Returns {"run_id", "parameters": [{"name",
// "unit", "value", "std", "start"}], "eigenvalues", "start_eigenvalues" ([{"re", "im"}],
// 1/s), "residuals": [{"group", "unit", "innovation_rms", "noise_std"}], "summary":
// {"converged", "termination", "iterations", "rounds", "seconds",
// "motor_torque_noise_std", "innovation_autocorrelation", "jacobian_condition"},
// "warnings"}. Throws std::invalid_argument naming the run and the missing channel or bad
// option.
nlohmann::json identify_joint_json(const core::io::TimeHistory& history, const std::string& run,
                                   const nlohmann::json& options);

using ServoServiceOptions = AnalysisServiceOptions;  // joint runs and identification results

class ServoService {
 public:
  using Options = ServoServiceOptions;
  ServoService(Participant& participant, const ServoServiceOptions& options);
  ~ServoService();
  uint64_t served() const;
  std::string status_json() const;  // RequestServer::status_json

 private:
  struct State;
  std::unique_ptr<State> state_;
  std::unique_ptr<RequestServer> server_;
};

}  // namespace modalab::services
