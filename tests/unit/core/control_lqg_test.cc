// Kalman filter and LQG (core/control/lqg.h): the scalar closed form, the filter Riccati
// equation's own residual, duality with the LQR equation, the separation principle, and
// output feedback of the traction drive from roll and pitch alone (journal note 2).
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <vector>

#include "core/control/lqg.h"
#include "core/control/response.h"
#include "core/control/traction_drive.h"

using namespace modalab::core::control;

namespace {

// ‖A P + P Aᵀ − P Cᵀ V⁻¹ C P + B W Bᵀ‖ / (‖BWBᵀ‖ + 2‖A‖‖P‖ + ‖P‖²‖CᵀV⁻¹C‖), computed here
// from the definition, not by the library.
double filter_residual(const StateSpace& s, const Eigen::MatrixXd& W, const Eigen::MatrixXd& V,
                       const Eigen::MatrixXd& P) {
  const Eigen::MatrixXd G = s.C.transpose() * V.inverse() * s.C;
  const Eigen::MatrixXd N = s.B * W * s.B.transpose();
  const Eigen::MatrixXd Res = s.A * P + P * s.A.transpose() - P * G * P + N;
  return Res.norm() / (N.norm() + 2 * s.A.norm() * P.norm() + P.squaredNorm() * G.norm());
}

std::vector<std::complex<double>> sorted(const Eigen::VectorXcd& v) {
  std::vector<std::complex<double>> e(v.data(), v.data() + v.size());
  std::sort(e.begin(), e.end(), [](auto a, auto b) {
    return a.imag() != b.imag() ? a.imag() < b.imag() : a.real() < b.real();
  });
  return e;
}

// Roll and pitch (outputs 2 and 3) of the traction drive.
StateSpace roll_and_pitch(const StateSpace& full) {
  StateSpace s = full;
  s.C = full.C.bottomRows(2);
  s.D = full.D.bottomRows(2);
  s.outputs = {full.outputs[2], full.outputs[3]};
  return s;
}

// Disturbance torques of 0.01 N·m RMS held over the rig's 1/2048 s samples, and encoders of
// 4096 counts per revolution (quantisation variance q²/12 per sample): intensities in
// (N·m)²·s and rad²·s.
const double kTs = 1.0 / 2048;
Eigen::MatrixXd rig_W() { return 1e-4 * kTs * Eigen::MatrixXd::Identity(2, 2); }
Eigen::MatrixXd encoder_V() {
  const double q = 2 * std::numbers::pi / 4096;
  return q * q / 12 * kTs * Eigen::MatrixXd::Identity(2, 2);
}

}  // namespace

TEST(Kalman, ScalarClosedForm) {
  // x' = a x + b w, y = c x + v: 2 a P − c² P² / V + b² W = 0,
  // P = V (a + sqrt(a² + c² b² W / V)) / c², observer pole −sqrt(a² + c² b² W / V).
  for (double a : {-1.0, 0.0, 2.0}) {
    StateSpace s;
    const double b = 0.5, c = 3.0, w = 2.0, v = 0.1;
    s.A = Eigen::MatrixXd::Constant(1, 1, a);
    s.B = Eigen::MatrixXd::Constant(1, 1, b);
    s.C = Eigen::MatrixXd::Constant(1, 1, c);
    s.D = Eigen::MatrixXd::Zero(1, 1);
    const Eigen::MatrixXd W = Eigen::MatrixXd::Constant(1, 1, w),
                          V = Eigen::MatrixXd::Constant(1, 1, v);
    const KalmanResult k = kalman_filter(s, W, V);
    const double root = std::sqrt(a * a + c * c * b * b * w / v);
    EXPECT_NEAR(k.P(0, 0), v * (a + root) / (c * c), 1e-13 * k.P(0, 0)) << a;
    EXPECT_NEAR(k.L(0, 0), k.P(0, 0) * c / v, 1e-13 * k.L(0, 0)) << a;
    EXPECT_NEAR(k.observer_eigenvalues(0).real(), -root, 1e-13 * root) << a;
    EXPECT_LE(filter_residual(s, W, V, k.P), 1e-15) << a;
  }
}

TEST(Kalman, TractionDriveFromRollAndPitchAlone) {
  const StateSpace full = traction_drive_model({});
  const StateSpace s = roll_and_pitch(full);
  const KalmanResult k = kalman_filter(s, rig_W(), encoder_V());
  ASSERT_EQ(k.L.rows(), 8);
  ASSERT_EQ(k.L.cols(), 2);
  EXPECT_LE(k.residual, 1e-12);
  EXPECT_LE(filter_residual(s, rig_W(), encoder_V(), k.P), 1e-12);
  EXPECT_EQ((k.P - k.P.transpose()).norm(), 0.0);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(k.P, Eigen::EigenvaluesOnly);
  EXPECT_GE(es.eigenvalues()(0), -1e-10 * es.eigenvalues().cwiseAbs().maxCoeff());
  // A − L C is stable, and these are its eigenvalues.
  const Eigen::VectorXcd direct =
      Eigen::EigenSolver<Eigen::MatrixXd>(s.A - k.L * s.C, false).eigenvalues();
  EXPECT_LT(direct.real().maxCoeff(), 0);
  const auto a = sorted(k.observer_eigenvalues), b = sorted(direct);
  for (size_t i = 0; i < a.size(); ++i)
    EXPECT_LT(std::abs(a[i] - b[i]), 1e-8 * std::abs(b[i])) << a[i] << " vs " << b[i];
  // Duality: the filter Riccati solution is the LQR one of (Aᵀ, Cᵀ, B W Bᵀ, V).
  const LqrResult dual =
      lqr(s.A.transpose(), s.C.transpose(), s.B * rig_W() * s.B.transpose(), encoder_V());
  EXPECT_LE((dual.S - k.P).norm(), 1e-12 * k.P.norm());
  EXPECT_LE((dual.K.transpose() - k.L).norm(), 1e-12 * k.L.norm());
}

TEST(Lqg, SeparationPrincipleOnTheTractionDrive) {
  // The note's LQR weights (SI), the observer from roll and pitch: the closed loop of
  // plant and observer has the eigenvalues of A − BK and of A − LC, and its step response
  // from x̂(0) = x(0) = 0 is that of the state feedback.
  const StateSpace full = traction_drive_model({});
  Eigen::VectorXd q = Eigen::VectorXd::Zero(8);
  q(4) = q(6) = 1;
  const LqrResult reg =
      lqr(full, q.asDiagonal().toDenseMatrix(), 0.05 * Eigen::MatrixXd::Identity(2, 2));
  const KalmanResult obs = kalman_filter(roll_and_pitch(full), rig_W(), encoder_V());
  const StateSpace cl = lqg_closed_loop(full, reg.K, obs.L, {2, 3});
  ASSERT_EQ(cl.n(), 16);
  ASSERT_EQ(cl.p(), 4);
  Eigen::VectorXcd expected(16);
  expected << reg.closed_loop_eigenvalues, obs.observer_eigenvalues;
  const auto a = sorted(Eigen::EigenSolver<Eigen::MatrixXd>(cl.A, false).eigenvalues());
  const auto b = sorted(expected);
  for (size_t i = 0; i < a.size(); ++i)
    EXPECT_LT(std::abs(a[i] - b[i]), 1e-6 * std::max(1.0, std::abs(b[i])))
        << a[i] << " vs " << b[i];
  ResponseOptions ro;
  ro.dt = 1e-4;
  ro.duration = 2.0;
  const Eigen::VectorXd roll = Eigen::VectorXd::Ones(2);
  const TimeResponse y_lqg = step_response(cl, roll, ro);
  const TimeResponse y_lqr = step_response(state_feedback(full, reg.K), roll, ro);
  const double scale = y_lqr.y.cwiseAbs().maxCoeff();
  EXPECT_LE((y_lqg.y - y_lqr.y).cwiseAbs().maxCoeff(), 1e-9 * scale);
  // The estimate error e = x − x̂ stays zero: both halves of the state agree.
  EXPECT_LE((y_lqg.x.leftCols(8) - y_lqg.x.rightCols(8)).cwiseAbs().maxCoeff(),
            1e-9 * y_lqg.x.cwiseAbs().maxCoeff());
}

TEST(Kalman, RefusesWhatHasNoStabilisingFilter) {
  const StateSpace full = traction_drive_model({});
  // Roll alone: the pitch integrator is unobservable (the note: four of eight states).
  StateSpace roll = full;
  roll.C = full.C.row(2);
  roll.D = full.D.row(2);
  roll.outputs = {full.outputs[2]};
  try {
    kalman_filter(roll, rig_W(), encoder_V().topLeftCorner(1, 1));
    ADD_FAILURE() << "roll alone accepted";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("(A, C) is not detectable"), std::string::npos) << m;
    EXPECT_NE(m.find("unobservable by the measured outputs"), std::string::npos) << m;
  }
  const StateSpace s = roll_and_pitch(full);
  try {
    kalman_filter(s, rig_W(), -encoder_V());
    ADD_FAILURE() << "negative V accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("V is not positive definite"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(kalman_filter(s, rig_W(), encoder_V().topLeftCorner(1, 1)), std::invalid_argument);
  EXPECT_THROW(kalman_filter(s, Eigen::MatrixXd::Identity(3, 3), encoder_V()),
               std::invalid_argument);
  // No process noise: the integrators are not excited, no stabilising filter.
  try {
    kalman_filter(s, Eigen::MatrixXd::Zero(2, 2), encoder_V());
    ADD_FAILURE() << "W = 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("not stabilisable"), std::string::npos) << e.what();
  }
  EXPECT_THROW(
      lqg_closed_loop(full, Eigen::MatrixXd::Zero(2, 8), Eigen::MatrixXd::Zero(8, 2), {2, 4}),
      std::invalid_argument);
}
