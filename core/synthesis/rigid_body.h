// Theoretical rigid-body modes of a free component from its mass properties (journal
// note 1: "for components B and C ... theoretically obtained rigid modes are used").
#pragma once

#include <Eigen/Dense>
#include <array>
#include <string>

namespace modalab::core::synthesis {

struct RigidBodyProperties {
  double mass_kg = 0;
  Eigen::Vector3d center_m = Eigen::Vector3d::Zero();       // centre of mass, global
  Eigen::Matrix3d inertia_kg_m2 = Eigen::Matrix3d::Zero();  // about the centre, global axes
  // Which rigid motions the component has: tx ty tz rx ry rz (global axes through the
  // centre). All six for a free body; fewer when it is partly constrained or when only
  // the motions the test sees are wanted (the note's three out-of-plane modes).
  std::array<bool, 6> motions{true, true, true, true, true, true};

  // Throws std::invalid_argument naming `who` when the mass is not > 0, the inertia is not
  // symmetric (relative 1e-9) and positive definite, a value is not finite, or no motion
  // is selected.
  void validate(const std::string& who) const;
  // The 6 × 6 rigid-body mass matrix about the centre: diag(m I₃, inertia).
  Eigen::Matrix<double, 6, 6> mass_matrix() const;
};

// Mass-normalised rigid-body modes: a 6 × k matrix T (k = selected motions) whose columns
// are motions [t (m); θ (rad)] of the centre with Tᵀ M_rb T = I (M_rb = mass_matrix()),
// zero frequency. Columns span exactly the selected motions: T = S V Λ^(-1/2) where
// Sᵀ M_rb S = V Λ Vᵀ. Units of a modal coordinate: √kg·m. Throws as validate().
Eigen::MatrixXd rigid_body_modes(const RigidBodyProperties& body, const std::string& who);

}  // namespace modalab::core::synthesis
