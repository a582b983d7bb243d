// Residual flexibility of a component's truncated modes (MacNeal 1971; Rubin 1975): what
// the modes above the test band contribute to the static flexibility at the joint points,
// R = G − Σ_kept φ φᵀ/(m ω²). Given in a spec, computed from a model, or estimated from
// the upper residuals of an FRF fit (ModalModel::upper_residual). How it enters the
// assembly (in series with the joints) is synthesis.h's; docs/synthesis.md derives it.
#pragma once

#include <Eigen/Dense>
#include <map>
#include <string>
#include <vector>

#include "core/modal/modal_model.h"

namespace modalab::core::synthesis {

// A component's residual flexibility at points. G is the static flexibility of a
// constrained component; for a free one the elastic (inertia-relief) flexibility, so R is
// the sum over the truncated elastic modes either way. Six DOFs per point, [ux uy uz rx ry
// rz] in global axes, point after point: `matrix` is 6p × 6p, symmetric positive
// semi-definite, in m/N, rad/N (= m/(N·m)) and rad/(N·m). Rows and columns of zeros are
// DOFs where it is not known (e.g. rotations, which a lateral test does not measure).
struct ResidualFlexibility {
  std::vector<Eigen::Vector3d> points;  // global, m
  Eigen::MatrixXd matrix;
  std::string source;  // where it came from, for the report ("spec", "fe", "upper residual")
};

// Throws std::invalid_argument naming `who` (e.g. "component B") when there is no point, a
// point is not finite, two points are within 1e-6 m, the matrix is not 6p × 6p, not finite,
// not symmetric (|R − Rᵀ| > 1e-9 max|R|), or not positive semi-definite (an eigenvalue
// below −1e-9 times the largest magnitude).
void validate_residual_flexibility(const ResidualFlexibility& residual, const std::string& who);

struct UpperResidualOptions {
  // Translations only (default): each point takes the driving-point residual of the
  // nearest measured node within this distance (m), cross terms between points from the
  // residual of one point's node to the other's when the fit has that reference.
  double max_node_distance_m = 0.1;
  // Rotations too: the residual at every measured DOF (as response and reference) is
  // fitted by the component's polynomial surface in both indices, R = (G E) U (G E)ᵀ
  // (E: value and slopes at the point, G: to global [u; θ]). Needs a square residual
  // (every measured DOF also a reference: a full roving test or reciprocity); a
  // point-load residual deflection is peaky, so the surface underestimates its peak.
  bool rotations_from_surface = false;
  int polynomial_order = 4;  // of that surface
  // Throws std::invalid_argument when the distance is not > 0 or the order is not 1..6.
  void validate() const;
};

// The residual flexibility at `points` (global, m) from fit.upper_residual (receptance
// equivalent, m/N for SI FRFs: core/modal/lsfd.h; real parts used) at the fit's
// translational response DOFs along one axis (others ignored), nodes from `nodes`
// (m). Rotational rows are zero unless options.rotations_from_surface. Appends a warning
// when cross terms between points are missing or had to be dropped to keep R positive
// semi-definite. Throws std::invalid_argument naming `who`: no upper residual, its size
// not dofs × references, a point with no driving point within max_node_distance_m (naming
// the point), rotations asked for but the residual is not square over the measured DOFs,
// too few points for the surface; options invalid.
ResidualFlexibility residual_flexibility_from_upper_residual(
    const std::map<int, Eigen::Vector3d>& nodes, const modal::ModalModel& fit,
    const std::vector<Eigen::Vector3d>& points, const UpperResidualOptions& options,
    const std::string& who, std::vector<std::string>* warnings = nullptr);

}  // namespace modalab::core::synthesis
