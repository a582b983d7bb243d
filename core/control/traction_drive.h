// The NASA-ORNL traction-drive joint (journal note 2, Eqs. 1-14): a coupled 4-DOF,
// 8-state model with the two motor torques as inputs.
#pragma once

#include "core/control/state_space.h"

namespace modalab::core::control {

// SI units: inertias kg·m², damping N·m·s/rad, K N·m/rad. Defaults are the note's values
// (inertias 1e-3 kg·m², damping 1e-6 N·m·s/rad). The note gives no b52; b52 = b51.
struct TractionDriveParameters {
  double J1 = 0.28e-3, J2 = 0.49e-3, J3 = 0.21e-3, J4 = 0.70e-3;
  double J51 = 5.6e-3, J52 = 2.8e-3, J6 = 3.5e-3;
  double Jc = 0;  // cross inertia; the note neglects it (Eq. 6 and below Eq. 10)
  double b1 = 21e-6, b2 = 28e-6, b3 = 21e-6, b4 = 21e-6, b51 = 21e-6, b52 = 21e-6, b6 = 21e-6;
  double nR = 30, n1 = 3.75;
  double K = 210;

  // Throws std::invalid_argument naming the parameter: inertias and K must be positive,
  // damping non-negative, ratios positive, Jc small enough that the inertia matrix of
  // Eqs. 9-10 stays positive definite.
  void validate() const;
};

// The combinations of TractionDriveParameters that Eqs. 7-14 actually contain: the model
// depends on the individual inertias and damping constants only through these (with the
// gear ratios), so they are all a test of the joint can determine (core/control/
// traction_drive_identification.h, docs/servo.md "Identification from a joint test").
// Roll and pitch are the diagonal of Eqs. 9-10: Jroll = J2eq − J3eq, Jpitch = J2eq + J3eq
// (kg·m²), broll = b2eq − b3eq, bpitch = b2eq + b3eq (N·m·s/rad).
struct TractionDriveEquivalent {
  double J1eq = 0, Jroll = 0, Jpitch = 0;  // Eq. 3; Eqs. 4-5 combined
  double b1eq = 0, broll = 0, bpitch = 0;
  double K = 0;               // N·m/rad
  double Jceq = 0;            // Eq. 6, couples ψ and φ
  double nR = 30, n1 = 3.75;  // gear ratios

  double J2eq() const { return 0.5 * (Jroll + Jpitch); }
  double J3eq() const { return 0.5 * (Jpitch - Jroll); }
  double b2eq() const { return 0.5 * (broll + bpitch); }
  double b3eq() const { return 0.5 * (bpitch - broll); }
  // Throws std::invalid_argument naming the field: inertias, K and ratios must be positive
  // and finite, damping >= 0, and [Jroll Jceq; Jceq Jpitch] positive definite.
  void validate() const;
};

// Eqs. 3-6 and their damping counterparts. Throws what p.validate() throws.
TractionDriveEquivalent equivalent_parameters(const TractionDriveParameters& p);

// The model of traction_drive_model (same states, inputs, outputs) from the equivalent
// parameters (another name: traction_drive_model({}) must stay unambiguous). Throws what
// e.validate() throws.
StateSpace equivalent_traction_drive_model(const TractionDriveEquivalent& e);

// x = [θ1, θ̇1, θ2, θ̇2, ψ, ψ̇, φ, φ̇] (rad, rad/s), u = [Tm1, Tm2] (N·m),
// y = [T1, T2 (N·m, Eqs. 11-12), ψ, φ (rad, Eqs. 13-14)]. With Jc != 0 the ψ/φ equations
// are solved together (J = Jceq = Jc/2n1² couples them).
StateSpace traction_drive_model(const TractionDriveParameters& p);

}  // namespace modalab::core::control
