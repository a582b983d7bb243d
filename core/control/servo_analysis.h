// The servo-joint evaluation of journal note 2 as one call: eigenvalues, controllability,
// observability for every subset of outputs, LQR and step responses, for the
// traction-drive joint or any state-space model (a ServoSpec). The report's JSON is the
// `servo` document of CONTRACT.md, shared by `modalab servo` and modalab-servod.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "core/control/care.h"
#include "core/control/lqg.h"
#include "core/control/response.h"
#include "core/control/servo_spec.h"
#include "core/control/structure.h"

namespace modalab::core::control {

struct ServoOptions {
  double step_duration_s = 3.0;  // step responses from 0 to this, s
  double step_dt_s = 1e-4;       // their sample time, s (resolves the 677 rad/s pair)
  int plot_points = 1500;        // points per response kept in the JSON report
  void validate() const;         // throws std::invalid_argument naming the field
};

struct ServoReport {
  Eigen::VectorXcd eigenvalues;  // open loop, 1/s, sorted by imaginary part then real
  StructureResult controllability;
  StructureResult observability;  // with all (selected) outputs
  std::vector<OutputSubsetObservability> observability_by_outputs;
  std::optional<LqrResult> lqr;
  // Steps of the "roll" input combination (both motor torques equal, 1 N·m each, for the
  // traction drive; input 0 otherwise): open loop, and closed loop under u = −K x + v.
  Eigen::VectorXd step_input;
  TimeResponse open_loop_step, closed_loop_step;
  std::vector<std::optional<StepInfo>> closed_loop_step_info;  // per output
  // With a "kalman" spec: the observer from the measured outputs; with "lqr" as well, the
  // LQG loop (u = −K x̂ + v): its 2n eigenvalues and its step from x̂(0) = x(0) = 0.
  std::optional<KalmanResult> kalman;
  Eigen::VectorXcd lqg_eigenvalues;
  TimeResponse lqg_step;
  std::vector<std::optional<StepInfo>> lqg_step_info;  // per output
  std::vector<std::string> notes;
};

// Throws std::invalid_argument for an invalid spec or options, and what lqr() throws for
// weights it refuses (not stabilisable, not detectable: the message names the mode).
ServoReport analyse_servo(const ServoSpec& spec, const ServoOptions& options = {});

// The CONTRACT.md `servo` JSON: {"eigenvalues", "controllable", "controllable_dimension",
// "observability": [{"outputs": [names], "observable_states"}], "lqr": {"gain",
// "closed_loop_eigenvalues", "residual", "Q", "R"}, "kalman": {"outputs", "gain",
// "observer_eigenvalues", "residual", "W", "V"}, "lqg": {"closed_loop_eigenvalues"},
// "step": {"t", "open_loop", "closed_loop", "lqg", "outputs", "closed_loop_info",
// "lqg_info"}, "notes"}.
std::string servo_report_json(const ServoSpec& spec, const ServoReport& report,
                              const ServoOptions& options = {});

// parse_servo_spec, analyse_servo and servo_report_json of a spec text: the one path of
// modalab-servod's "analyse" requests and `modalab servo`. Throws what they throw (a bad
// spec: the message names `where` and the parameter).
std::string analyse_servo_spec(const std::string& spec_json, const std::string& where);

}  // namespace modalab::core::control
