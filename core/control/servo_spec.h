// The servo spec of CONTRACT.md ("Servo spec (JSON)"): the traction-drive joint by its
// parameters, or a general state-space model, with the outputs to study and LQR weights.
#pragma once

#include <Eigen/Dense>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/control/state_space.h"
#include "core/control/traction_drive.h"

namespace modalab::core::control {

struct ServoSpec {
  std::string model;                     // "traction-drive" | "state-space"
  TractionDriveParameters parameters;    // model == "traction-drive"
  std::vector<std::string> notes;        // what the parser assumed (b52 = b51, Jc = 0)
  StateSpace system;                     // the model's state-space form
  std::vector<int> outputs;              // output indices selected ("outputs"); all if empty
  std::optional<Eigen::VectorXd> lqr_q;  // diagonal of Q (state weights)
  std::optional<Eigen::VectorXd> lqr_r;  // diagonal of R (input weights)
  // "kalman": a steady-state Kalman observer from some outputs (the note: roll and pitch
  // alone make the joint observable) and, with "lqr", the LQG output feedback.
  struct Kalman {
    std::vector<int> outputs;  // measured outputs of `system` (indices), at least one
    Eigen::VectorXd W;         // diagonal intensity of noise on each input, (input unit)²·s
    Eigen::VectorXd V;         // diagonal intensity of noise on each measured output, (unit)²·s
  };
  std::optional<Kalman> kalman;
};

// Parses the JSON text of a servo spec. `where` names the source in messages (a file
// name). Throws std::invalid_argument naming the parameter or key at fault: a missing or
// non-numeric traction-drive parameter, a negative inertia, matrices of the wrong shape,
// an unknown output name, Q or R of the wrong length, R with an entry <= 0 (not positive
// definite), Q with an entry < 0; for "kalman": no or unknown outputs, W of the wrong
// length or negative, V of the wrong length or with an entry <= 0.
ServoSpec parse_servo_spec(const std::string& json_text, const std::string& where);
// The same from JSON already parsed, moved in (a large state-space model is not printed
// and parsed again: 1.5 s of an 80 MB model's 3.3 s read).
ServoSpec parse_servo_spec_json(nlohmann::json spec, const std::string& where);

}  // namespace modalab::core::control
