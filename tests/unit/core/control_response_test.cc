// Time responses and step figures (core/control/response.h): analytic first- and
// second-order systems, and journal note 2's open-loop runs of the traction drive.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <numbers>

#include "core/control/care.h"
#include "core/control/response.h"
#include "core/control/traction_drive.h"

using namespace modalab::core::control;

namespace {
StateSpace first_order(double a, double b) {  // y = x, x' = −a x + b u
  StateSpace s;
  s.A = Eigen::MatrixXd::Constant(1, 1, -a);
  s.B = Eigen::MatrixXd::Constant(1, 1, b);
  s.C = Eigen::MatrixXd::Identity(1, 1);
  s.D = Eigen::MatrixXd::Zero(1, 1);
  return s;
}
StateSpace second_order(double wn, double zeta) {  // wn² / (s² + 2ζwn s + wn²)
  StateSpace s;
  s.A.resize(2, 2);
  s.A << 0, 1, -wn * wn, -2 * zeta * wn;
  s.B = Eigen::MatrixXd::Zero(2, 1);
  s.B(1, 0) = wn * wn;
  s.C = Eigen::MatrixXd::Zero(1, 2);
  s.C(0, 0) = 1;
  s.D = Eigen::MatrixXd::Zero(1, 1);
  return s;
}
}  // namespace

TEST(Response, FirstOrderStepAndImpulseAreExact) {
  const double a = 2.0, b = 3.0;
  const StateSpace s = first_order(a, b);
  ResponseOptions o;
  o.dt = 1e-3;
  o.duration = 5;
  TimeResponse r = step_response(s, Eigen::VectorXd::Ones(1), o);
  ASSERT_EQ(r.t.size(), 5001);
  for (Eigen::Index k = 0; k < r.t.size(); k += 250)
    EXPECT_NEAR(r.y(k, 0), b / a * (1 - std::exp(-a * r.t(k))), 1e-13);
  TimeResponse h = impulse_response(s, Eigen::VectorXd::Ones(1), o);
  for (Eigen::Index k = 0; k < h.t.size(); k += 250)
    EXPECT_NEAR(h.y(k, 0), b * std::exp(-a * h.t(k)), 1e-12);
  // Rise 10-90 %: ln 9 / a; settling (2 %): ln 50 / a; no overshoot. Linear interpolation
  // between samples: error O(dt²).
  StepInfo i = step_info(s, 0, 0, o);
  EXPECT_NEAR(i.steady_state, b / a, 1e-14);
  EXPECT_NEAR(i.rise_time, std::log(9.0) / a, 1e-6);
  EXPECT_NEAR(i.settling_time, std::log(50.0) / a, 1e-6);
  EXPECT_EQ(i.overshoot_percent, 0);
  EXPECT_TRUE(i.settled);
}

TEST(Response, SecondOrderOvershootAndPeakTime) {
  for (double zeta : {0.1, 0.3, 0.5, 0.7}) {
    const double wn = 5;
    ResponseOptions o;
    o.dt = 1e-4;
    o.duration = 20;
    StepInfo i = step_info(second_order(wn, zeta), 0, 0, o);
    const double wd = wn * std::sqrt(1 - zeta * zeta);
    // Overshoot exp(−πζ/√(1−ζ²)), peak at π/wd: sampled maximum, error O(dt²) in value.
    EXPECT_NEAR(i.overshoot_percent,
                100 * std::exp(-std::numbers::pi * zeta / std::sqrt(1 - zeta * zeta)), 1e-4);
    EXPECT_NEAR(i.peak_time, std::numbers::pi / wd, o.dt);
    EXPECT_NEAR(i.steady_state, 1, 1e-14);
    // Rise time: the 10 % and 90 % crossings of the analytic response
    // 1 − e^{−ζwn t}(cos wd t + ζ/√(1−ζ²) sin wd t), found by bisection.
    auto y = [&](double t) {
      return 1 - std::exp(-zeta * wn * t) *
                     (std::cos(wd * t) + zeta / std::sqrt(1 - zeta * zeta) * std::sin(wd * t));
    };
    auto cross = [&](double level) {
      double lo = 0, hi = std::numbers::pi / wd;  // y rises monotonically up to the first peak
      for (int k = 0; k < 200; ++k) (y(0.5 * (lo + hi)) < level ? lo : hi) = 0.5 * (lo + hi);
      return 0.5 * (lo + hi);
    };
    EXPECT_NEAR(i.rise_time, cross(0.9) - cross(0.1), 1e-6);
    // The 2 % settling time lies near the envelope estimate 4/(ζ wn), never beyond
    // ln(50/√(1−ζ²))/(ζ wn) (where the envelope enters the band for good).
    EXPECT_LE(i.settling_time, std::log(50 / std::sqrt(1 - zeta * zeta)) / (zeta * wn) + o.dt);
    EXPECT_TRUE(i.settled);
  }
}

TEST(Response, RejectsBadInput) {
  const StateSpace s = first_order(1, 1);
  ResponseOptions o;
  o.dt = 0;
  EXPECT_THROW(step_response(s, Eigen::VectorXd::Ones(1), o), std::invalid_argument);
  o.dt = 0.1;
  EXPECT_THROW(step_response(s, Eigen::VectorXd::Ones(2), o), std::invalid_argument);
  EXPECT_THROW(step_info(s, 1, 0, o), std::invalid_argument);
  // The open-loop traction drive ramps: no steady state.
  try {
    step_info(traction_drive_model({}), 0, 2, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("not asymptotically stable"), std::string::npos);
  }
  EXPECT_THROW(state_feedback(s, Eigen::MatrixXd::Ones(2, 1)), std::invalid_argument);
}

// --- Journal note 2, open-loop runs ---------------------------------------------------------

TEST(TractionDriveResponse, EqualTorquesRollOppositeTorquesPitchAndTheAnglesRamp) {
  const StateSpace s = traction_drive_model({});
  ResponseOptions o;
  o.dt = 1e-3;
  o.duration = 100;  // ≫ 1/0.075 s: the speeds have settled
  TimeResponse roll = step_response(s, Eigen::Vector2d(1, 1), o);
  TimeResponse pitch = step_response(s, Eigen::Vector2d(1, -1), o);
  const Eigen::Index N = roll.t.size();
  const double psi_end = roll.y(N - 1, 2), phi_end = pitch.y(N - 1, 3);
  EXPECT_GT(std::abs(psi_end), 1);
  EXPECT_GT(std::abs(phi_end), 1);
  // No pitch under equal torques, no roll under opposite ones: zero up to the rounding of
  // a ramp that reaches 3.7e4 rad over 1e5 steps (observed 2.4e-11 and 1.2e-10 relative).
  EXPECT_LT(roll.y.col(3).cwiseAbs().maxCoeff(), 1e-9 * std::abs(psi_end));
  EXPECT_LT(pitch.y.col(2).cwiseAbs().maxCoeff(), 1e-9 * std::abs(phi_end));
  // "The slope of the angular response curve becomes constant eventually": the roll speed
  // at the end equals the steady-state speed where the damping takes all the torque.
  const double w_end = roll.x(N - 1, 5), w_before = roll.x(N - 1001, 5);
  EXPECT_NEAR(w_end, w_before, 1e-3 * std::abs(w_end));
  std::cout << "  unit equal torques: roll speed " << w_end << " rad/s, roll " << psi_end
            << " rad at 100 s; opposite: pitch speed " << pitch.x(N - 1, 7) << " rad/s\n";
}

TEST(TractionDriveResponse, TorqueDistributionWithoutSpeedReduction) {
  // "results obtained using n_R = 1 and n_1 = 1, and for a motor torque of 7×10⁻³ N·m
  // indicated that ... the torque at the drive roller output reaches a peak of about
  // 8.4×10⁻³ N·m and eventually settles down to a value of about 3.5×10⁻³ N·m."
  TractionDriveParameters p;
  p.nR = 1;
  p.n1 = 1;
  const StateSpace s = traction_drive_model(p);
  // Two runs, both exact at their samples: a fine one for the ≈ 300 Hz torque oscillation
  // (20 µs: the sampled peak is within 0.1 % of the true one) and a coarse one for the
  // steady state.
  ResponseOptions fine, coarse;
  fine.dt = 2e-5;
  fine.duration = 0.2;
  coarse.dt = 0.05;
  coarse.duration = 600;  // the flexible pairs (−0.03 1/s) have decayed by e^{-18}
  const double Tm = 7e-3;
  const double b1eq = p.b1 + p.b2;  // Eq. 3's analogue with n_R = 1
  struct Case {
    const char* name;
    Eigen::Vector2d u;
    double peak, final;  // what the stated model gives (N·m)
  };
  for (const Case& c : {Case{"motor 1 alone", {Tm, 0}, 11.68e-3, 3.779e-3},
                        Case{"equal torques", {Tm, Tm}, 11.59e-3, 3.621e-3}}) {
    const Eigen::VectorXd T1 = step_response(s, c.u, fine).y.col(0);
    const TimeResponse r = step_response(s, c.u, coarse);
    const Eigen::Index N = r.t.size();
    const double final = r.y(N - 1, 0);
    std::cout.precision(6);
    std::cout << "  n_R = n_1 = 1, " << c.name << ": T1 peak " << T1.maxCoeff() << " N·m, final "
              << final << " N·m (note: 8.4e-3 and 3.5e-3)\n";
    EXPECT_NEAR(T1.maxCoeff(), c.peak, 0.01e-3);
    EXPECT_NEAR(final, c.final, 0.002e-3);
    // Invariant of Eq. 7 at constant speed (n_R = 1): T1 = Tm1 − b1eq θ̇1.
    EXPECT_NEAR(final, c.u(0) - b1eq * r.x(N - 1, 1), 1e-5 * Tm);  // residue of the flexible decay
    // The torque never reverses: the roller is loaded in one direction throughout.
    EXPECT_GE(T1.minCoeff(), -1e-12);
  }
}
