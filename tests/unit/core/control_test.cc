// State-space, exact ZOH discretisation and the traction-drive model of journal note 2.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>

#include "core/control/state_space.h"
#include "core/control/traction_drive.h"
#include "tests/support/error_message.h"

using namespace modalab::core::control;

TEST(DiscretizeZoh, FirstOrderMatchesTheAnalyticStepResponse) {
  // x' = -a x + b u; for u held at 1: x(t) = b/a (1 - e^{-a t}), exactly at the samples.
  const double a = 3.0, b = 2.0, dt = 0.01;
  StateSpace s;
  s.A = Eigen::MatrixXd::Constant(1, 1, -a);
  s.B = Eigen::MatrixXd::Constant(1, 1, b);
  s.C = Eigen::MatrixXd::Identity(1, 1);
  s.D = Eigen::MatrixXd::Zero(1, 1);
  StateSpace d = discretize_zoh(s, dt);
  double x = 0;
  for (int k = 1; k <= 500; ++k) {
    x = d.A(0, 0) * x + d.B(0, 0);
    EXPECT_NEAR(x, b / a * (1 - std::exp(-a * k * dt)), 1e-14);
  }
}

TEST(DiscretizeZoh, OscillatorPolesMapToExpOfContinuousPoles) {
  const double w = 2 * std::numbers::pi * 50, z = 0.02, dt = 1.0 / 2048;
  StateSpace s;
  s.A.resize(2, 2);
  s.A << 0, 1, -w * w, -2 * z * w;
  s.B = Eigen::MatrixXd::Zero(2, 1);
  s.B(1, 0) = 1;
  s.C = Eigen::MatrixXd::Identity(2, 2);
  s.D = Eigen::MatrixXd::Zero(2, 1);
  StateSpace d = discretize_zoh(s, dt);
  auto pc = Eigen::EigenSolver<Eigen::MatrixXd>(s.A).eigenvalues();
  auto pd = Eigen::EigenSolver<Eigen::MatrixXd>(d.A).eigenvalues();
  for (int i = 0; i < 2; ++i) {
    std::complex<double> expected = std::exp(pc(i) * dt);
    double best = 1e9;
    for (int j = 0; j < 2; ++j) best = std::min(best, std::abs(pd(j) - expected));
    EXPECT_LT(best, 1e-12);  // eigenvalue accuracy: a few hundred eps for |z| ~ 1
  }
}

TEST(DiscretizeZoh, RejectsBadInput) {
  StateSpace s;
  s.A = Eigen::MatrixXd::Zero(2, 3);
  s.B = Eigen::MatrixXd::Zero(2, 1);
  s.C = Eigen::MatrixXd::Zero(1, 2);
  s.D = Eigen::MatrixXd::Zero(1, 1);
  try {
    discretize_zoh(s, 0.1);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("square"), std::string::npos);
  }
  s.A = Eigen::MatrixXd::Zero(2, 2);
  s.A(1, 1) = NAN;
  EXPECT_THROW(discretize_zoh(s, 0.1), std::invalid_argument);
  s.A(1, 1) = 0;
  EXPECT_THROW(discretize_zoh(s, 0.0), std::invalid_argument);
}

TEST(StateSpaceValidate, ContinuousAnalysesRefuseADiscreteModelByName) {
  StateSpace s;
  s.A = -Eigen::MatrixXd::Identity(2, 2);
  s.B = Eigen::MatrixXd::Ones(2, 1);
  s.C = Eigen::MatrixXd::Ones(1, 2);
  s.D = Eigen::MatrixXd::Zero(1, 1);
  EXPECT_NO_THROW(s.validate_continuous("lqr"));
  s.dt = 0.01;
  EXPECT_NO_THROW(s.validate());
  try {
    s.validate_continuous("lqr");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("lqr: the model is discrete (dt = 0.01"),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("lqr takes continuous models only"), std::string::npos);
  }
  // validate() comes first: a shape error is reported as such, not as "discrete".
  s.B = Eigen::MatrixXd::Ones(3, 1);
  try {
    s.validate_continuous("lqr");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).find("discrete"), std::string::npos) << e.what();
  }
}

namespace {
// Eigenvalues sorted by imaginary part, then real part.
std::vector<std::complex<double>> eig(const TractionDriveParameters& p) {
  auto e = Eigen::EigenSolver<Eigen::MatrixXd>(traction_drive_model(p).A).eigenvalues();
  std::vector<std::complex<double>> v(e.data(), e.data() + e.size());
  std::sort(v.begin(), v.end(), [](auto a, auto b) {
    return a.imag() != b.imag() ? a.imag() > b.imag() : a.real() < b.real();
  });
  return v;
}
// The note prints two decimals: the computed value must round to the printed one.
void expect_printed(double computed, double printed) {
  EXPECT_NEAR(computed, printed, 0.005 + 1e-12) << computed << " does not print as " << printed;
}
void expect_note_case(const TractionDriveParameters& p, double w1, double s1, double w2, double s2,
                      double real_pole) {
  auto v = eig(p);
  ASSERT_EQ(v.size(), 8u);
  expect_printed(v[0].imag(), w1);
  expect_printed(v[0].real(), s1);
  expect_printed(v[1].imag(), w2);
  expect_printed(v[1].real(), s2);
  int zeros = 0, reals = 0;
  for (auto z : v) {
    if (std::abs(z) < 1e-6)
      ++zeros;
    else if (std::abs(z.imag()) < 1e-9) {
      ++reals;
      expect_printed(z.real(), real_pole);
    }
  }
  EXPECT_EQ(zeros, 2);  // the two free integrators (motor rigid-body modes)
  EXPECT_EQ(reals, 2);
}
}  // namespace

TEST(TractionDrive, NominalEigenvaluesAreTheNotes) {
  // -0.03 ± j677.10, -0.02 ± j659.48, -0.07, -0.07, 0, 0
  expect_note_case({}, 677.10, -0.03, 659.48, -0.02, -0.07);
}

TEST(TractionDrive, TenfoldDampingEigenvaluesAreTheNotes) {
  TractionDriveParameters p;
  for (double* b : {&p.b1, &p.b2, &p.b3, &p.b4, &p.b51, &p.b52, &p.b6}) *b *= 10;
  expect_note_case(p, 677.10, -0.25, 659.48, -0.25, -0.75);
}

TEST(TractionDrive, SoftRollerEigenvaluesAreTheNotes) {
  TractionDriveParameters p;
  p.K = 21;
  expect_note_case(p, 214.12, -0.03, 208.55, -0.02, -0.07);
}

TEST(TractionDrive, EqualTorquesRollOppositeTorquesPitch) {
  // Invariant of Eqs. 7-10: equal motor torques excite no pitch, opposite ones no roll.
  StateSpace s = traction_drive_model({});
  Eigen::Vector2d equal(1, 1), opposite(1, -1);
  StateSpace d = discretize_zoh(s, 1e-4);
  Eigen::VectorXd x1 = Eigen::VectorXd::Zero(8), x2 = x1;
  for (int k = 0; k < 20000; ++k) {
    x1 = d.A * x1 + d.B * equal;
    x2 = d.A * x2 + d.B * opposite;
  }
  EXPECT_GT(std::abs(x1(4)), 1e-3);
  EXPECT_LT(std::abs(x1(6)), 1e-12 * std::abs(x1(4)) + 1e-15);
  EXPECT_GT(std::abs(x2(6)), 1e-3);
  EXPECT_LT(std::abs(x2(4)), 1e-12 * std::abs(x2(6)) + 1e-15);
}

TEST(TractionDrive, RejectsBadParametersByName) {
  TractionDriveParameters p;
  p.J3 = -1;
  try {
    traction_drive_model(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("J3"), std::string::npos);
  }
  p = {};
  p.Jc = 1.0;  // far larger than the direct inertias
  EXPECT_THROW(traction_drive_model(p), std::invalid_argument);
}

#include "core/control/servo_spec.h"

TEST(ServoSpec, ParsesTheTractionDriveWithTheNotesAssumptions) {
  const std::string text = R"({"model": "traction-drive",
    "parameters": {"J1": 0.28e-3, "J2": 0.49e-3, "J3": 0.21e-3, "J4": 0.70e-3, "J51": 5.6e-3,
                   "J52": 2.8e-3, "J6": 3.5e-3, "b1": 21e-6, "b2": 28e-6, "b3": 21e-6,
                   "b4": 21e-6, "b51": 21e-6, "b6": 21e-6, "nR": 30, "n1": 3.75, "K": 210},
    "outputs": ["psi", "phi"],
    "lqr": {"Q": [0,0,0,0,1,0,1,0], "R": [0.05, 0.05]}})";
  ServoSpec s = parse_servo_spec(text, "spec.json");
  EXPECT_EQ(s.parameters.b52, s.parameters.b51);
  EXPECT_EQ(s.parameters.Jc, 0.0);
  EXPECT_EQ(s.notes.size(), 2u);
  EXPECT_EQ(s.outputs, (std::vector<int>{2, 3}));
  EXPECT_EQ(s.system.n(), 8);
  ASSERT_TRUE(s.lqr_r);
  EXPECT_EQ((*s.lqr_r)(1), 0.05);
  EXPECT_LT((s.system.A - traction_drive_model({}).A).norm(), 1e-12 * s.system.A.norm());
}

TEST(ServoSpec, BadSpecsNameTheParameter) {
  auto message = [](const std::string& text) {
    return modalab::test::error_message([&] { parse_servo_spec(text, "spec.json"); });
  };
  const std::string base =
      R"("J1": 0.28e-3, "J2": 0.49e-3, "J3": 0.21e-3, "J4": 0.70e-3, "J51": 5.6e-3,
      "J52": 2.8e-3, "J6": 3.5e-3, "b1": 21e-6, "b2": 28e-6, "b3": 21e-6, "b4": 21e-6,
      "b51": 21e-6, "b6": 21e-6, "nR": 30, "n1": 3.75)";
  EXPECT_NE(message(R"({"model": "traction-drive", "parameters": {)" + base + "}}")
                .find("parameter K is missing"),
            std::string::npos);
  std::string neg = base;
  neg.replace(neg.find("\"J4\": 0.70e-3"), 13, "\"J4\": -0.70e-3");
  EXPECT_NE(message(R"({"model": "traction-drive", "parameters": {)" + neg + R"(, "K": 210}})")
                .find("J4"),
            std::string::npos);
  EXPECT_NE(message(R"({"model": "traction-drive", "parameters": {)" + base +
                    R"(, "K": 210}, "lqr": {"Q": [0,0,0,0,1,0,1,0], "R": [0.05, 0]}})")
                .find("R must be positive definite"),
            std::string::npos);
  EXPECT_NE(
      message(R"({"model": "state-space", "A": [[0, 1], [0]], "B": [[0], [1]], "C": [[1, 0]]})")
          .find("\"A\" row 1"),
      std::string::npos);
  EXPECT_NE(message(R"({"model": "magic"})").find("\"model\""), std::string::npos);
  // A model that is not a string (a fuzz finding: it escaped as nlohmann's type_error).
  EXPECT_NE(message(R"({"model": {"J1": 1}})").find("\"model\" must be"), std::string::npos);
  EXPECT_NE(message("not json").find("spec.json"), std::string::npos);
}

#include "core/control/servo_analysis.h"

namespace {
const char* kNoteSpec = R"({"model": "traction-drive",
    "parameters": {"J1": 0.28e-3, "J2": 0.49e-3, "J3": 0.21e-3, "J4": 0.70e-3, "J51": 5.6e-3,
                   "J52": 2.8e-3, "J6": 3.5e-3, "b1": 21e-6, "b2": 28e-6, "b3": 21e-6,
                   "b4": 21e-6, "b51": 21e-6, "b6": 21e-6, "nR": 30, "n1": 3.75, "K": 210},
    "lqr": {"Q": [0,0,0,0,1,0,1,0], "R": [0.05, 0.05]},
    "kalman": {"outputs": ["psi", "phi"], "W": [4.8828e-8, 4.8828e-8],
               "V": [9.5748e-11, 9.5748e-11]}})";
}  // namespace

TEST(ServoAnalysis, ClosedLoopRollStepHasTheFiguresOfFig3a) {
  // Fig. 3a: "good rise time has been achieved without introducing a large overshoot. Also,
  // fast settling". The rigid-body closed loop is two pairs at −7.07 ± j7.07 (SI weights):
  // ζ = 1/√2, ωn = 10 rad/s, so the roll step is that of a second-order system with
  // overshoot e^{−π} = 4.32 %, 10-90 % rise 0.2150 s (from its analytic response) and 2 %
  // settling within 4/(ζωn) = 0.566 s of the envelope; the flexible pairs barely show.
  // Fig. 3b: the open loop ramps (free integrators).
  const ServoReport r = analyse_servo(parse_servo_spec(kNoteSpec, "spec"));
  ASSERT_TRUE(r.lqr);
  ASSERT_EQ(r.closed_loop_step_info.size(), 4u);
  ASSERT_TRUE(r.closed_loop_step_info[2]);  // psi
  const StepInfo& psi = *r.closed_loop_step_info[2];
  const double zeta = 1 / std::sqrt(2.0), wn = 10.0;
  // The second-order step 1 − e^{−ζωn t}(cos ωd t + ζ/√(1−ζ²) sin ωd t), its crossings by
  // bisection.
  const double wd = wn * std::sqrt(1 - zeta * zeta);
  auto y = [&](double t) {
    return 1 - std::exp(-zeta * wn * t) *
                   (std::cos(wd * t) + zeta / std::sqrt(1 - zeta * zeta) * std::sin(wd * t));
  };
  auto cross = [&](double level) {
    double a = 0, b = std::numbers::pi / wd;
    for (int i = 0; i < 100; ++i) (y(0.5 * (a + b)) < level ? a : b) = 0.5 * (a + b);
    return 0.5 * (a + b);
  };
  EXPECT_NEAR(psi.overshoot_percent, 100 * std::exp(-std::numbers::pi), 0.05);
  EXPECT_NEAR(psi.rise_time, cross(0.9) - cross(0.1), 2e-3);  // the poles are 7.0707-7.0724
  EXPECT_LT(psi.settling_time, 4 / (zeta * wn) + 0.05);
  EXPECT_GT(psi.settling_time, 0.4);
  // Steady state: the DC gain of the loop, 1/(K_ψ) per unit torque pair.
  EXPECT_GT(psi.steady_state, 0);
  // Pitch does not move under equal torques; the open-loop roll ramps.
  EXPECT_FALSE(r.closed_loop_step_info[3]);
  const Eigen::Index last = r.open_loop_step.t.size() - 1;
  EXPECT_GT(r.open_loop_step.y(last, 2), 1.9 * r.open_loop_step.y(last / 2, 2));  // a ramp
}

TEST(ServoAnalysis, LqgFromRollAndPitchThroughTheSpec) {
  const ServoSpec spec = parse_servo_spec(kNoteSpec, "spec");
  ASSERT_TRUE(spec.kalman);
  EXPECT_EQ(spec.kalman->outputs, (std::vector<int>{2, 3}));
  const ServoReport r = analyse_servo(spec);
  ASSERT_TRUE(r.kalman);
  EXPECT_LE(r.kalman->residual, 1e-12);
  EXPECT_LT(r.kalman->observer_eigenvalues.real().maxCoeff(), 0);
  ASSERT_EQ(r.lqg_eigenvalues.size(), 16);
  EXPECT_LT(r.lqg_eigenvalues.real().maxCoeff(), 0);
  // Separation: the LQG step is the LQR step.
  ASSERT_EQ(r.lqg_step.y.rows(), r.closed_loop_step.y.rows());
  EXPECT_LE((r.lqg_step.y - r.closed_loop_step.y).cwiseAbs().maxCoeff(),
            1e-9 * r.closed_loop_step.y.cwiseAbs().maxCoeff());
  const std::string j = servo_report_json(spec, r);
  EXPECT_NE(j.find("\"observer_eigenvalues\""), std::string::npos);
  EXPECT_NE(j.find("\"lqg_info\""), std::string::npos);
}

TEST(ServoSpec, BadKalmanSpecsNameTheKey) {
  auto message = [](const std::string& kalman) {
    std::string text = kNoteSpec;
    text.replace(text.find("\"kalman\""), std::string::npos, "\"kalman\": " + kalman + "}");
    return modalab::test::error_message(
        [&] { analyse_servo(parse_servo_spec(text, "spec.json")); });
  };
  EXPECT_NE(message(R"({"outputs": ["psi"], "W": [1e-8, 1e-8]})").find("\"kalman\" needs"),
            std::string::npos);
  EXPECT_NE(message(R"({"outputs": ["yaw"], "W": [1e-8, 1e-8], "V": [1]})")
                .find("\"kalman\".outputs: output \"yaw\""),
            std::string::npos);
  EXPECT_NE(message(R"({"outputs": ["psi", "phi"], "W": [1e-8], "V": [1, 1]})")
                .find("\"kalman\".W has 1 entries"),
            std::string::npos);
  EXPECT_NE(message(R"({"outputs": ["psi", "phi"], "W": [1e-8, 1e-8], "V": [1, 0]})")
                .find("V must be positive definite"),
            std::string::npos);
  // Roll alone cannot see the pitch integrator: the analysis refuses, naming the pair.
  EXPECT_NE(message(R"({"outputs": ["psi"], "W": [1e-8, 1e-8], "V": [1e-10]})")
                .find("(A, C) is not detectable"),
            std::string::npos);
}
