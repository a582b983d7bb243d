// Journal note 2, "Dynamic Evaluation of the NASA-ORNL Traction-Drive Joint": equivalent
// inertias Eqs. 3-6, equations of motion Eqs. 7-10, outputs Eqs. 11-14.
#include "core/control/traction_drive.h"

#include <cmath>
#include <stdexcept>

#include "core/detail/format.h"

namespace modalab::core::control {
namespace {

void positive(double v, const char* name) {
  if (!(v > 0) || !std::isfinite(v))
    throw std::invalid_argument(std::string("traction drive: ") + name + " must be positive, is " +
                                detail::number(v));
}

void nonneg(double v, const char* name) {
  if (!(v >= 0) || !std::isfinite(v))
    throw std::invalid_argument(std::string("traction drive: ") + name + " must be >= 0, is " +
                                detail::number(v));
}

}  // namespace

void TractionDriveParameters::validate() const {
  positive(J1, "J1");
  positive(J2, "J2");
  positive(J3, "J3");
  positive(J4, "J4");
  positive(J51, "J51");
  positive(J52, "J52");
  positive(J6, "J6");
  positive(nR, "nR");
  positive(n1, "n1");
  positive(K, "K");
  nonneg(b1, "b1");
  nonneg(b2, "b2");
  nonneg(b3, "b3");
  nonneg(b4, "b4");
  nonneg(b51, "b51");
  nonneg(b52, "b52");
  nonneg(b6, "b6");
  if (!std::isfinite(Jc)) throw std::invalid_argument("traction drive: Jc is not finite");
}

void TractionDriveEquivalent::validate() const {
  positive(J1eq, "J1eq");
  positive(Jroll, "Jroll");
  positive(Jpitch, "Jpitch");
  positive(K, "K");
  positive(nR, "nR");
  positive(n1, "n1");
  nonneg(b1eq, "b1eq");
  nonneg(broll, "broll");
  nonneg(bpitch, "bpitch");
  if (!std::isfinite(Jceq)) throw std::invalid_argument("traction drive: Jceq is not finite");
  if (Jroll * Jpitch - Jceq * Jceq <= 0)
    throw std::invalid_argument(
        "traction drive: Jc too large, the roll/pitch inertia matrix "
        "of Eqs. 9-10 is not positive definite");
}

TractionDriveEquivalent equivalent_parameters(const TractionDriveParameters& p) {
  p.validate();
  const double nR = p.nR, n1 = p.n1;
  const double J2eq = p.J3 + p.J4 / (n1 * n1) + (p.J51 + p.J52 + p.J6) / (4 * n1 * n1);  // (4)
  const double J3eq = (p.J52 + p.J6 - p.J51) / (4 * n1 * n1);                            // (5)
  const double b2eq = p.b3 + p.b4 / (n1 * n1) + (p.b51 + p.b52 + p.b6) / (4 * n1 * n1);
  const double b3eq = (p.b52 + p.b6 - p.b51) / (4 * n1 * n1);
  TractionDriveEquivalent e;
  e.J1eq = p.J1 + p.J2 / (nR * nR);  // (3)
  e.Jroll = J2eq - J3eq;
  e.Jpitch = J2eq + J3eq;
  e.b1eq = p.b1 + p.b2 / (nR * nR);
  e.broll = b2eq - b3eq;
  e.bpitch = b2eq + b3eq;
  e.K = p.K;
  e.Jceq = p.Jc / (2 * n1 * n1);  // (6)
  e.nR = nR;
  e.n1 = n1;
  return e;
}

StateSpace traction_drive_model(const TractionDriveParameters& p) {
  return equivalent_traction_drive_model(equivalent_parameters(p));
}

StateSpace equivalent_traction_drive_model(const TractionDriveEquivalent& e) {
  e.validate();
  const double nR = e.nR, n1 = e.n1, K = e.K;

  // Second-order form M q'' + C q' + S q = F u with q = [θ1, θ2, ψ, φ].
  Eigen::Matrix4d M = Eigen::Matrix4d::Zero(), C = M, S = M;
  M(0, 0) = M(1, 1) = e.J1eq;
  M(2, 2) = e.Jroll;
  M(3, 3) = e.Jpitch;
  M(2, 3) = M(3, 2) = e.Jceq;
  C(0, 0) = C(1, 1) = e.b1eq;
  C(2, 2) = e.broll;
  C(3, 3) = e.bpitch;
  // (7), (8)
  S(0, 0) = K / (nR * nR);
  S(0, 2) = -K * n1 / nR;
  S(0, 3) = -K * n1 / nR;
  S(1, 1) = K / (nR * nR);
  S(1, 2) = -K * n1 / nR;
  S(1, 3) = +K * n1 / nR;
  // (9), (10)
  S(2, 2) = K;
  S(2, 0) = -K / (2 * n1 * nR);
  S(2, 1) = -K / (2 * n1 * nR);
  S(3, 3) = K;
  S(3, 0) = -K / (2 * n1 * nR);
  S(3, 1) = +K / (2 * n1 * nR);
  Eigen::Matrix<double, 4, 2> F = Eigen::Matrix<double, 4, 2>::Zero();
  F(0, 0) = 1;
  F(1, 1) = 1;

  const Eigen::Matrix4d Minv = M.inverse();
  const Eigen::Matrix4d MS = Minv * S, MC = Minv * C;
  const Eigen::Matrix<double, 4, 2> MF = Minv * F;
  StateSpace sys;
  sys.A = Eigen::MatrixXd::Zero(8, 8);
  sys.B = Eigen::MatrixXd::Zero(8, 2);
  // State order x = [q1, q1', q2, q2', q3, q3', q4, q4'].
  for (int i = 0; i < 4; ++i) {
    sys.A(2 * i, 2 * i + 1) = 1;
    for (int j = 0; j < 4; ++j) {
      sys.A(2 * i + 1, 2 * j) = -MS(i, j);
      sys.A(2 * i + 1, 2 * j + 1) = -MC(i, j);
    }
    sys.B(2 * i + 1, 0) = MF(i, 0);
    sys.B(2 * i + 1, 1) = MF(i, 1);
  }
  sys.C = Eigen::MatrixXd::Zero(4, 8);
  sys.C(0, 0) = K / nR;
  sys.C(0, 4) = -K * n1;
  sys.C(0, 6) = -K * n1;  // (11)
  sys.C(1, 2) = K / nR;
  sys.C(1, 4) = -K * n1;
  sys.C(1, 6) = +K * n1;  // (12)
  sys.C(2, 4) = 1;        // (13)
  sys.C(3, 6) = 1;        // (14)
  sys.D = Eigen::MatrixXd::Zero(4, 2);
  sys.inputs = {"Tm1", "Tm2"};
  sys.outputs = {"T1", "T2", "psi", "phi"};
  sys.states = {"theta1", "theta1_dot", "theta2", "theta2_dot", "psi", "psi_dot", "phi", "phi_dot"};
  return sys;
}

}  // namespace modalab::core::control
