// Joint elements of a synthesis (journal note 1: "each joint is modeled as a one-beam
// finite element"): a massless Euler-Bernoulli 3-D beam from point a to point b, or six
// springs between coincident points. DOF order at each end: ux uy uz rx ry rz, end a then
// end b (12 DOFs); translations in m, rotations in rad.
#pragma once

#include <Eigen/Dense>
#include <array>
#include <string>

namespace modalab::core::synthesis {

using Matrix12d = Eigen::Matrix<double, 12, 12>;

// CONTRACT.md "Synthesis spec": local x runs from a to b, y_axis made normal to x gives
// local y, z = x × y. EIy, EIz bend about local y and z, GJ twists about x, EA stretches.
struct BeamProperties {
  double EA = 0;   // N
  double EIy = 0;  // N·m²
  double EIz = 0;  // N·m²
  double GJ = 0;   // N·m²
  Eigen::Vector3d y_axis = Eigen::Vector3d::UnitY();
};

// Springs between coincident points, in global axes: N/m for kx, ky, kz, N·m/rad for
// krx, kry, krz.
struct SpringProperties {
  std::array<double, 6> k{0, 0, 0, 0, 0, 0};
};

// The 12 × 12 stiffness of the beam in its local axes (Przemieniecki's frame element
// without shear deformation): axial EA/L, torsion GJ/L, bending in x-y with EIz (v, θz)
// and in x-z with EIy (w, θy, θy = -dw/dx). Symmetric, positive semi-definite with the
// six rigid-body motions as null space. Throws std::invalid_argument when length <= 0 or a
// stiffness is negative or not finite.
Matrix12d beam_stiffness_local(double EA, double EIy, double EIz, double GJ, double length);

// Rows: the local x, y, z axes (unit) in global coordinates, for a beam from a to b (m).
// Throws std::invalid_argument when a and b coincide (|b - a| <= 1e-12 m) or y_axis is
// (nearly, within 1e-6 rad) parallel to a→b or zero.
Eigen::Matrix3d beam_frame(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                           const Eigen::Vector3d& y_axis);

// The beam's 12 × 12 stiffness in global axes, Tᵀ K_local T with T = diag(R, R, R, R),
// R = beam_frame. Same throws as the two functions above.
Matrix12d beam_stiffness_global(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                const BeamProperties& beam);

// [k, -k; -k, k] with k = diag(springs.k), global axes. Throws std::invalid_argument when a
// stiffness is negative or not finite.
Matrix12d spring_stiffness(const SpringProperties& springs);

// 6 × 6 map from the rigid motion of a body [t (m); θ (rad)], referred to `reference`
// (m), to the motion [u; θ] of `point` (m): u = t + θ × (point - reference).
Eigen::Matrix<double, 6, 6> rigid_transfer(const Eigen::Vector3d& reference,
                                           const Eigen::Vector3d& point);

}  // namespace modalab::core::synthesis
