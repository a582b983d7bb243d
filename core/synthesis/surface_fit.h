// Rotational DOFs from measured lateral modes (journal note 1, Eqs. 3-4): a least-squares
// polynomial surface w(x, y) = c1 + c2 x + c3 y + c4 x² + c5 xy + c6 y² + c7 x³ + ... over
// a component's measuring points, in the plane normal to the measured direction; its
// value and slopes at a joint point give the translation and the two rotations there.
#pragma once

#include <Eigen/Dense>
#include <string>
#include <vector>

namespace modalab::core::synthesis {

// The local frame a component's lateral measurement is fitted in. The normal is the
// measured direction; e1, e2 are the principal in-plane axes of the nodes (SVD of their
// projected coordinates), so a rectangular grid gets axes along its edges, which keeps
// the fit's design matrix well conditioned. (e1, e2, normal) is right-handed.
struct MeasurementPlane {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();   // centroid of the nodes, m
  Eigen::Vector3d e1 = Eigen::Vector3d::UnitX();      // unit
  Eigen::Vector3d e2 = Eigen::Vector3d::UnitY();      // unit
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // unit, the measured direction
  // Angle (degrees, 0..90) between the measured direction and the normal of the nodes'
  // best-fit plane (smallest singular vector of the centred coordinates): large when the
  // nodes do not lie in a plane normal to what was measured.
  double tilt_deg = 0;
  // RMS distance of the nodes from their best-fit plane (m): 0 for a flat component.
  double flatness_rms_m = 0;

  // In-plane coordinates (m) of a global point (m): its projection on (e1, e2).
  Eigen::Vector2d local(const Eigen::Vector3d& point) const;
  // Signed distance (m) of a global point from the plane along the normal.
  double height(const Eigen::Vector3d& point) const;
};

// The plane of `points` (global, m) for a measurement along `measured_direction` (any
// length > 0; normalised). Throws std::invalid_argument when fewer than 3 points are given,
// the direction is zero or not finite, or the projected points are collinear (no plane).
MeasurementPlane measurement_plane(const std::vector<Eigen::Vector3d>& points,
                                   const Eigen::Vector3d& measured_direction);

struct SurfaceFitOptions {
  // Highest complete polynomial order tried (note: "does not exceed the fourth order").
  int max_order = 4;
  // An order is supported when there are at least as many points as coefficients and the
  // design matrix (coordinates scaled to [-1, 1]) has reciprocal condition number
  // σ_min/σ_max above this: below it the point layout cannot resolve the highest terms
  // (e.g. 4 rows of points cannot carry y⁴).
  double min_reciprocal_condition = 1e-9;
  // Warn when the accepted order's condition number exceeds this (noise is amplified by
  // up to this factor into the coefficients).
  double warn_condition_number = 1e4;
  // Warn when a mode's RMS fit residual exceeds this fraction of the RMS of its values.
  double warn_relative_residual = 0.05;
  // Throws std::invalid_argument when max_order is not 1..6 or a threshold is not > 0.
  void validate() const;
};

// The monomial exponents (px, py) of a complete polynomial of the given order, in the
// note's order: 1, x, y, x², xy, y², x³, x²y, ... ((order+1)(order+2)/2 terms).
std::vector<std::pair<int, int>> polynomial_terms(int order);

// A least-squares polynomial surface basis over fixed points: the linear map from values
// at the points to coefficients, shared by every mode of a component.
struct SurfaceFit {
  int order = 0;  // total order used (of its highest term)
  // Highest power of each in-plane axis (e1, e2 of the MeasurementPlane) among the terms:
  // both equal `order` for a complete polynomial; one lower when the layout cannot carry
  // that direction's highest power (4 rows of points: y up to y³).
  int degree_x = 0, degree_y = 0;
  int max_order_tried = 0;      // the order asked for
  std::string order_reason;     // why this order (points, rank)
  double condition_number = 0;  // σ_max/σ_min of the scaled design matrix
  Eigen::Vector2d center =
      Eigen::Vector2d::Zero();  // coordinate scaling ξ = (x - center)/half_span
  Eigen::Vector2d half_span = Eigen::Vector2d::Ones();
  Eigen::MatrixXd design;                  // points × terms, in scaled coordinates
  Eigen::MatrixXd pseudo_inverse;          // terms × points: c = pinv · w
  std::vector<std::pair<int, int>> terms;  // (power of x, power of y) per coefficient

  // 3 × points operator: rows give w, ∂w/∂x, ∂w/∂y (1/m) at `point` (local, m) from the
  // values at the fit's points. Valid for any point; the fit extrapolates outside them.
  Eigen::Matrix<double, 3, Eigen::Dynamic> evaluation_operator(const Eigen::Vector2d& point) const;
  // RMS residual of the fit of `values` (one column per mode) relative to the RMS of the
  // values, per column (0 for a zero column).
  Eigen::VectorXd relative_residuals(const Eigen::MatrixXd& values) const;
};

// Fits the highest order up to options.max_order that `points` (local, m) support: the
// complete polynomial of that order, or, when the layout cannot resolve it, the most of
// its terms with the powers of x and y capped per direction (degree_x, degree_y; the
// reason says which). Throws std::invalid_argument when not even a plane (order 1) is
// supported: fewer than 3 points or collinear points. Options are validated.
SurfaceFit fit_surface(const std::vector<Eigen::Vector2d>& points,
                       const SurfaceFitOptions& options = {});

}  // namespace modalab::core::synthesis
