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

// x = [θ1, θ̇1, θ2, θ̇2, ψ, ψ̇, φ, φ̇] (rad, rad/s), u = [Tm1, Tm2] (N·m),
// y = [T1, T2 (N·m, Eqs. 11-12), ψ, φ (rad, Eqs. 13-14)]. With Jc != 0 the ψ/φ equations
// are solved together (J = Jceq = Jc/2n1² couples them).
StateSpace traction_drive_model(const TractionDriveParameters& p);

}  // namespace modalab::core::control
