// The modal model every identification method produces and every consumer (synthesis,
// reduction, the services' JSON and UFF 55 export) reads: poles, mode shapes at response
// DOFs, participation at reference DOFs, quality figures. Shared by core/modal (pLSCF,
// SSI-COV, ERA, stabilization) and core/synthesis.
#pragma once

#include <Eigen/Dense>
#include <complex>
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "core/data/dof.h"

namespace modalab::core::modal {

// A measurement degree of freedom: node id and direction code as in UFF record 6
// (1..3 +X..+Z, 4..6 +RX..+RZ, negative for the opposite sense; 0 scalar).
using data::Dof;  // core/data/dof.h

// Continuous-time pole λ (rad/s) of an under-damped mode: λ = -ζω + jω√(1-ζ²).
// Natural frequency ω = |λ| (rad/s), damping ratio ζ = -Re λ / |λ|.
inline double natural_frequency_hz(std::complex<double> pole) {
  return std::abs(pole) / (2 * std::numbers::pi);
}
inline double damping_ratio(std::complex<double> pole) {
  const double w = std::abs(pole);
  return w > 0 ? -pole.real() / w : 0.0;
}
// The pole of a mode with natural frequency f (Hz) and damping ratio ζ (0 <= ζ < 1), upper
// half plane.
std::complex<double> pole_from(double frequency_hz, double damping_ratio);

struct Mode {
  std::complex<double> pole{0, 0};  // rad/s, Im > 0
  double frequency_hz = 0;          // natural frequency |λ|/2π
  double damping_ratio = 0;         // -Re λ/|λ|
  // Mode shape at the model's response DOFs (ModalModel::dofs), complex. For an FRF fit
  // it is the residue column scaled as documented by the method (unit modal A when
  // `scaled` says so); for output-only methods it is unscaled (largest component real, 1).
  Eigen::VectorXcd shape;
  // Modal participation at the reference DOFs (ModalModel::references); empty for
  // output-only methods.
  Eigen::VectorXcd participation;
  double mpc = 0;  // modal phase collinearity, 0..1 (1: real mode)
  double mpd = 0;  // mean phase deviation, degrees (0: real mode)
  // Spread of the cluster of stable poles this mode was selected from (one standard
  // deviation); 0 when it was not selected from a stabilization diagram.
  double frequency_std_hz = 0;
  double damping_std = 0;
  int cluster_size = 0;
  // Unit-modal-mass scaling when a driving point (response DOF == reference DOF) exists:
  // the shape is then mass-normalised (real normal mode ψ with ψᵀMψ = 1, units 1/√kg).
  bool mass_normalised = false;
  std::optional<double> modal_mass;  // kg, for the shape as stored, when known
  std::string name;                  // e.g. "1st bending", when a test names it
};

struct ModalModel {
  std::string method;           // "polymax", "ssi-cov", "era", "uff55", ...
  std::vector<Dof> dofs;        // response DOFs, one per shape component
  std::vector<Dof> references;  // reference (input) DOFs, one per participation component
  std::vector<Mode> modes;      // ascending frequency
  // Residual terms of an FRF fit, per response (rows) and reference (cols): lower residual
  // (mass-line, in units of FRF·(rad/s)²) and upper residual (stiffness-line, in FRF units);
  // empty when the method has none.
  Eigen::MatrixXcd lower_residual, upper_residual;
  double band_hz[2] = {0, 0};
};

// One pole of one model order of a parametric identification (pLSCF, SSI-COV, ERA), before
// any selection: what a stabilization diagram is drawn from.
struct PoleEstimate {
  std::complex<double> pole{0, 0};  // rad/s, Im > 0 (one of each conjugate pair)
  // Shape estimate at the response DOFs (SSI-COV, ERA: C·ψ); may be empty (pLSCF).
  Eigen::VectorXcd shape;
  // Modal participation vector at the references (pLSCF, ERA with inputs); may be empty.
  Eigen::VectorXcd participation;
};

// The poles of one model order. `order` is the method's own order parameter (pLSCF:
// polynomial order; SSI-COV and ERA: state dimension).
struct OrderPoles {
  int order = 0;
  std::vector<PoleEstimate> poles;
};
using PoleSweep = std::vector<OrderPoles>;  // ascending order

// Modal assurance criterion |aᴴb|² / ((aᴴa)(bᴴb)), 0..1. Throws std::invalid_argument
// when the sizes differ or a vector is zero.
double mac(const Eigen::VectorXcd& a, const Eigen::VectorXcd& b);
// MAC between every column of A (rows) and of B (columns). Same preconditions.
Eigen::MatrixXd mac_matrix(const Eigen::MatrixXcd& a, const Eigen::MatrixXcd& b);
// AutoMAC of the columns of A.
Eigen::MatrixXd auto_mac(const Eigen::MatrixXcd& a);
// Modal phase collinearity (Pappa, Elliott and Schenk 1993): 1 for a real (monophase)
// shape, 0 for a circular one. Throws for a zero vector.
double mpc(const Eigen::VectorXcd& shape);
// Mean phase deviation (degrees) of the components from the best straight line through
// them in the complex plane, weighted by magnitude: 0 for a real shape, up to 90.
double mpd(const Eigen::VectorXcd& shape);
// The shape rotated so its largest component is real positive, divided by that component's
// magnitude (largest component becomes 1).
Eigen::VectorXcd normalize_shape(const Eigen::VectorXcd& shape);

// The modes of a `fit` result JSON (CONTRACT.md: {"modes": [{"frequency_hz", "damping_ratio",
// "shape": [{"node", "direction", "re", "im"}], "mass_normalised"?, "modal_mass"?, "pole"?}]}),
// as modalab-modald stores it, as a modal model. Every mode must list the same DOFs in the
// same order (the first mode's). Throws std::invalid_argument "<where>: modes[k] ..." naming
// the key at fault: no "modes" array or an empty one, a missing or non-numeric
// frequency_hz/damping_ratio, a shape entry without node/direction/re/im, DOFs differing
// from the first mode's, a non-positive modal_mass.
ModalModel modal_model_from_json(const nlohmann::json& result, const std::string& where);
// The inverse for the keys above ({"method", "modes": [...]}); exact for doubles.
nlohmann::json modal_model_to_json(const ModalModel& model);

}  // namespace modalab::core::modal
