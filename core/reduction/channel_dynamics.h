// Actuator and sensor dynamics in test data (issue 5, journal note 3: "test data, besides
// system dynamics, also include actuator and sensor dynamics"). A measured FRF is
// H_meas(jω) = S(jω)·G(jω)·A(jω), with A = diag(actuator channels) at the inputs and
// S = diag(sensor channels) at the outputs. Given models of A and S, this recovers the
// flexible structure's own resonance indices (γ, σ of the note's Eqs. 2-4) from the
// joint ones, and builds the exact series connection S·G·A of a structure model.
#pragma once

#include <Eigen/Dense>
#include <complex>
#include <string>
#include <vector>

#include "core/control/state_space.h"
#include "core/signal/frf_set.h"

namespace modalab::core::reduction {

// The dynamics of one actuator or sensor channel, single input single output:
//   - a transfer function N(s)/D(s), `num` and `den` the polynomial coefficients in s,
//     highest power first (units: channel output per channel input, s in rad/s), or
//   - a state-space model (A, B, C, D) with one input and one output (used when `den`
//     is empty).
struct ChannelModel {
  std::vector<double> num, den;
  control::StateSpace ss;

  bool is_transfer_function() const { return !den.empty(); }
  // Throws std::invalid_argument naming `field` and the entry at fault: a non-finite
  // coefficient or matrix entry ("den[1]", "A"), an empty num, a zero leading den
  // coefficient, a non-proper transfer function (deg num > deg den), a state-space model
  // that is not SISO or not continuous, or a pole with Re λ ≥ 0 (not stable: its own
  // response would dominate the test data and S·G·A has no Gramians).
  void validate(const std::string& field) const;
  // The frequency response at s = jω (ω in rad/s, ≥ 0). Precondition: validate() passed.
  std::complex<double> response(double omega) const;
  // A minimal-size realisation: the transfer function in controllable canonical form
  // (deg den states), or the state-space model itself. Precondition: validate() passed.
  control::StateSpace state_space() const;
  // "tf num [..] den [..]" or "state-space, N states", for reports.
  std::string describe() const;
};

// The channel models of one side (the actuators or the sensors): a single model for every
// channel, or one per channel in the channels' order (the model's inputs/outputs, or the
// FRFs' reference/response DOFs in first-seen order).
struct ChannelDynamics {
  std::vector<ChannelModel> channels;
  std::string field;  // what names it in errors, e.g. "--actuator-model act.json"

  bool empty() const { return channels.empty(); }
  // Channel k's model. Throws std::invalid_argument when there are several models and
  // their number is not `count` (naming field, `what` = "inputs"/"outputs" and both counts).
  const ChannelModel& at(size_t k, size_t count, const std::string& what) const;
};

// Parses a channel model file's JSON text: {"num": [...], "den": [...]}, or {"A": [[..]],
// "B": [[..]], "C": [[..]], "D": [[..]]?} (D defaults to 0), or {"channels": [model, ...]}
// with one such model per channel. Every model is validated. Throws std::invalid_argument
// naming `field` and the key at fault (not JSON, both or neither of num/den and A, a
// non-number, and everything ChannelModel::validate throws).
ChannelDynamics channel_dynamics_from_json(const std::string& text, const std::string& field);

// The series connection u → first → second → y: x = [x1; x2],
// A = [A1 0; B2 C1 A2], B = [B1; B2 D1], C = [D2 C1  C2], D = D2 D1.
// Throws std::invalid_argument when second.m() != first.p() or a model is invalid.
control::StateSpace series(const control::StateSpace& first, const control::StateSpace& second);

// The joint model S·G·A of a structure model g (p outputs, m inputs): each input through
// its actuator channel, each output through its sensor channel. Either side may be empty
// (no dynamics there). Throws as series() and ChannelDynamics::at.
control::StateSpace joint_model(const control::StateSpace& g, const ChannelDynamics& actuator,
                                const ChannelDynamics& sensor);

// The smallest |channel(jω)| relative to the largest over `omegas` (rad/s) below which a
// channel counts as having a zero there: dividing by it would amplify the data's own
// relative error (1e-7 for single-precision UFF ordinates) past 10 %.
inline constexpr double kChannelZeroRelative = 1e-6;

// S(jω)⁻¹·H·A(jω)⁻¹ for one p×m FRF matrix H at ω (rad/s): each row divided by its
// sensor's response, each column by its actuator's. Throws std::invalid_argument naming
// the field, the channel and ω (in Hz) when a channel's |response| is below
// kChannelZeroRelative × `reference_gain` of that channel (see channel_reference_gains),
// or when the counts do not match.
Eigen::MatrixXcd remove_channel_dynamics(const Eigen::MatrixXcd& H, double omega,
                                         const ChannelDynamics& actuator,
                                         const ChannelDynamics& sensor,
                                         const std::vector<double>& actuator_reference,
                                         const std::vector<double>& sensor_reference);

// The largest |channel_k(jω)| over `omegas` (rad/s), per channel k < count: the scale for
// the zero check above. Throws as ChannelDynamics::at.
std::vector<double> channel_reference_gains(const ChannelDynamics& side, size_t count,
                                            const std::string& what,
                                            const std::vector<double>& omegas);

// The structure's FRFs from measured ones: remove_channel_dynamics at every line (the
// reference gains taken over the grid). Coherence and averages are kept. Throws as
// remove_channel_dynamics (naming the line's frequency).
signal::FrfSet remove_channel_dynamics(const signal::FrfSet& measured,
                                       const ChannelDynamics& actuator,
                                       const ChannelDynamics& sensor);

}  // namespace modalab::core::reduction
