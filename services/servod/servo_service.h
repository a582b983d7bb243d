// modalab-servod's work (journal note 2), two request kinds:
//  - "analyse": body the servo spec JSON of CONTRACT.md, answered with the `servo` report
//    (eigenvalues, controllability, observability per output subset, LQR, Kalman/LQG, steps);
//  - "identify": body {"run_id": "j1", "use_encoders": bool?, "max_rounds": n?}, a stored
//    joint run (motor torques, tachometers, roller torques, encoders: the traction-drive
//    rig's channels) read from the service's store or from modalab-ingestd, answered with
//    the identification JSON (core::control::identify_joint_json) plus "result_id", the
//    stored result.
// `modalab servo` runs the same core functions (core::control::analyse_servo_spec,
// identify_joint_json) in process for files.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "services/common/run_reader.h"

namespace modalab::services {

class Participant;  // services/common/dds.h (for .cc files only)

class RequestServer;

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
