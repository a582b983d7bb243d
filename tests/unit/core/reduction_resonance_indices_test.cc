// Test-data sources for reduction (core/reduction/resonance_indices.h): the modal state-space model
// of measured modes, FRFs read from UFF 58, resonances of measured FRFs and the note's
// indices from them, against the exact model.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <random>

#include "core/io/uff.h"
#include "core/reduction/balanced.h"
#include "core/reduction/channel_dynamics.h"
#include "core/reduction/modal.h"
#include "core/reduction/resonance_indices.h"
#include "tests/support/error_message.h"

namespace modalab::core::reduction {
namespace {
constexpr double kPi = std::numbers::pi;
using Cd = std::complex<double>;

// Three well-separated, lightly damped modes at DOFs 1:+Z, 2:+Z, 3:+Z with modal masses.
modal::ModalModel three_modes() {
  modal::ModalModel m;
  m.method = "test";
  m.dofs = {{1, 3}, {2, 3}, {3, 3}};
  const double f[] = {10, 25, 47}, z[] = {0.01, 0.02, 0.015}, mass[] = {2.0, 1.5, 0.5};
  const double shapes[3][3] = {{1.0, 0.8, 0.4}, {0.7, -0.3, -1.0}, {0.9, -0.5, 0.8}};
  for (int r = 0; r < 3; ++r) {
    modal::Mode mode;
    mode.frequency_hz = f[r];
    mode.damping_ratio = z[r];
    mode.pole = modal::pole_from(f[r], z[r]);
    mode.shape = Eigen::VectorXcd(3);
    for (int k = 0; k < 3; ++k) mode.shape(k) = shapes[r][k];
    mode.modal_mass = mass[r];
    m.modes.push_back(mode);
  }
  return m;
}

// Receptance of the model in closed form: Σ ψ_a ψ_s / (m (ω_r² − ω² + 2jζ_rω_rω)).
Cd receptance(const modal::ModalModel& m, int a, int s, double w) {
  Cd h = 0;
  for (const auto& mode : m.modes) {
    const double wr = 2 * kPi * mode.frequency_hz;
    h += mode.shape(a).real() * mode.shape(s).real() /
         (*mode.modal_mass * Cd(wr * wr - w * w, 2 * mode.damping_ratio * wr * w));
  }
  return h;
}

TEST(ModalStateSpace, TransferFunctionIsTheModalSumForEveryOutputQuantity) {
  const modal::ModalModel m = three_modes();
  for (OutputQuantity q :
       {OutputQuantity::kDisplacement, OutputQuantity::kVelocity, OutputQuantity::kAcceleration}) {
    // Actuator at 1:+Z, sensor at 3:-Z (the opposite sense negates the shape component).
    const control::StateSpace sys = modal_state_space(m, {1, 3}, {3, -3}, q);
    ASSERT_EQ(sys.n(), 6);
    EXPECT_NO_THROW(modal_blocks(sys.A));
    const FrequencyResponse g(sys);
    for (double fh : {1.0, 9.9, 10.0, 30.0, 47.2, 200.0}) {
      const double w = 2 * kPi * fh;
      const Cd jw(0, w), p = q == OutputQuantity::kDisplacement ? 1.0
                             : q == OutputQuantity::kVelocity   ? jw
                                                                : jw * jw;
      const Cd expect = -p * receptance(m, 0, 2, w);
      EXPECT_LT(std::abs(g(w)(0, 0) - expect), 1e-10 * std::abs(expect))
          << to_string(q) << " " << fh << " Hz";
    }
  }
}

TEST(ModalStateSpace, SingleModeHsvInClosedForm) {
  // One mode, velocity output: both HSVs are |b||c|/(4ζω), b = ψ_a/m, c = ψ_s.
  modal::ModalModel m;
  m.dofs = {{5, 1}, {6, 2}};
  modal::Mode mode;
  mode.frequency_hz = 12;
  mode.damping_ratio = 0.02;
  mode.shape = Eigen::VectorXcd(2);
  mode.shape << 0.6, -1.3;
  mode.modal_mass = 4;
  m.modes = {mode};
  const control::StateSpace sys = modal_state_space(m, {5, 1}, {6, 2}, OutputQuantity::kVelocity);
  const double w = 2 * kPi * 12, gamma = (0.6 / 4) * 1.3 / (4 * 0.02 * w);
  const HsvResult h = hankel_singular_values(sys);
  ASSERT_EQ(h.hsv.size(), 2);
  EXPECT_NEAR(h.hsv(0), gamma, 1e-10 * gamma);
  EXPECT_NEAR(h.hsv(1), gamma, 1e-10 * gamma);
  // The note's Eq. 2 holds exactly for velocity output: γ = 0.5 |H(jω)|.
  const TestDataResult td = test_data_indices(resonances_from_model(sys));
  ASSERT_EQ(td.modes.size(), 1u);
  EXPECT_NEAR(td.modes[0].hsv, gamma, 1e-9 * gamma);
  // A mass-normalised mode needs no modal mass: m = 1.
  m.modes[0].modal_mass.reset();
  m.modes[0].mass_normalised = true;
  const HsvResult h1 =
      hankel_singular_values(modal_state_space(m, {5, 1}, {6, 2}, OutputQuantity::kVelocity));
  EXPECT_NEAR(h1.hsv(0), 4 * gamma, 1e-10 * gamma);
}

// The FRF matrix of `sys` (1×1) as a UFF 58 file, read back as an FrfSet.
signal::FrfSet frfs_through_uff(const control::StateSpace& sys, double df, double f_max,
                                int spec_type) {
  const FrequencyResponse g(sys);
  io::UffFile uff;
  io::UffFunction fn;
  fn.function_type = 4;
  fn.ordinate_precision = 6;
  fn.response_node = 3;
  fn.response_direction = -3;
  fn.reference_node = 1;
  fn.reference_direction = 3;
  fn.x_start = df;
  fn.dx = df;
  fn.abscissa.spec_data_type = 18;
  fn.ordinate.spec_data_type = spec_type;
  fn.ordinate_denominator.spec_data_type = 13;
  for (double f = df; f <= f_max + 1e-9; f += df) {
    const Cd h = g(2 * kPi * f)(0, 0);
    fn.re.push_back(h.real());
    fn.im.push_back(h.imag());
  }
  uff.functions.push_back(fn);
  const auto file = std::filesystem::temp_directory_path() /
                    ("reduction_frf_" + std::to_string(::getpid()) + ".uff");
  io::write_uff(file, uff);
  const signal::FrfSet set = signal::frf_set_from_uff(io::read_uff(file), file);
  std::filesystem::remove(file);
  return set;
}

TEST(FrfResonances, IndicesFromMeasuredFrfsMatchTheExactModel) {
  const modal::ModalModel m = three_modes();
  for (OutputQuantity q : {OutputQuantity::kDisplacement, OutputQuantity::kVelocity}) {
    const control::StateSpace sys = modal_state_space(m, {1, 3}, {3, -3}, q);
    const signal::FrfSet frf =
        frfs_through_uff(sys, 0.02, 80, q == OutputQuantity::kVelocity ? 11 : 8);
    ASSERT_EQ(frf.outputs.size(), 1u);
    EXPECT_EQ(frf.outputs[0], (modal::Dof{3, -3}));
    EXPECT_EQ(frf.inputs[0], (modal::Dof{1, 3}));
    EXPECT_EQ(frf.type, q == OutputQuantity::kVelocity ? signal::FrfType::kMobility
                                                       : signal::FrfType::kReceptance);
    const auto found = resonances_from_frfs(frf);
    ASSERT_EQ(found.size(), 3u) << to_string(q);
    std::vector<Resonance> res;
    for (const auto& r : found) res.push_back(r.resonance);
    const TestDataResult from_frf = test_data_indices(res);
    const TestDataResult from_model = test_data_indices(resonances_from_model(sys));
    const HsvResult exact = hankel_singular_values(sys);
    ASSERT_EQ(from_model.modes.size(), 3u);
    for (int i = 0; i < 3; ++i) {
      const auto &a = from_frf.modes[size_t(i)], &b = from_model.modes[size_t(i)];
      EXPECT_NEAR(a.resonance.omega, b.resonance.omega, 2e-3 * b.resonance.omega) << i;
      EXPECT_NEAR(a.resonance.zeta, b.resonance.zeta, 0.02 * b.resonance.zeta) << i;
      EXPECT_NEAR(a.hsv, b.hsv, 0.01 * b.hsv) << i;
      EXPECT_NEAR(a.cost, b.cost, 0.02 * b.cost) << i;
      // And γ against the exact HSVs of the mode (each mode gives two nearly equal HSVs).
      double nearest = INFINITY;
      for (Eigen::Index k = 0; k < exact.hsv.size(); ++k)
        if (std::abs(exact.hsv(k) - a.hsv) < std::abs(nearest - a.hsv)) nearest = exact.hsv(k);
      EXPECT_NEAR(a.hsv, nearest, 0.03 * nearest) << to_string(q) << " mode " << i;
    }
    // Given frequencies find the same peaks.
    ResonanceSearchOptions o;
    o.frequencies_hz = {10.3, 24.5, 47};
    const auto given = resonances_from_frfs(frf, o);
    ASSERT_EQ(given.size(), 3u);
    for (int i = 0; i < 3; ++i)
      EXPECT_DOUBLE_EQ(given[size_t(i)].frequency_hz, found[size_t(i)].frequency_hz);
    // A band around the middle mode only.
    o.frequencies_hz.clear();
    o.band_hz = {20, 30};
    const auto mid = resonances_from_frfs(frf, o);
    ASSERT_EQ(mid.size(), 1u);
    EXPECT_NEAR(mid[0].frequency_hz, found[1].frequency_hz, 1e-12);
  }
}

TEST(TestDataBadInput, ErrorsNameTheModeTheDofOrTheFile) {
  modal::ModalModel m = three_modes();
  EXPECT_NE(modalab::test::error_message([&] {
              modal_state_space(m, {9, 3}, {1, 3}, OutputQuantity::kVelocity);
            }).find("actuator DOF 9:+Z"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              modal_state_space(m, {1, 3}, {2, 1}, OutputQuantity::kVelocity);
            }).find("sensor DOF 2:+X"),
            std::string::npos);
  modal::ModalModel no_mass = m;
  no_mass.modes[1].modal_mass.reset();
  EXPECT_NE(modalab::test::error_message([&] {
              modal_state_space(no_mass, {1, 3}, {2, 3}, OutputQuantity::kVelocity);
            }).find("mode 2 (25 Hz): no modal mass"),
            std::string::npos);
  modal::ModalModel complex_shape = m;
  complex_shape.modes[0].shape(1) = Cd(0.8, 0.3);
  EXPECT_NE(modalab::test::error_message([&] {
              modal_state_space(complex_shape, {1, 3}, {2, 3}, OutputQuantity::kVelocity);
            }).find("mode 1 (10 Hz): the shape is complex"),
            std::string::npos);
  modal::ModalModel undamped = m;
  undamped.modes[2].damping_ratio = 0;
  EXPECT_NE(modalab::test::error_message([&] {
              modal_state_space(undamped, {1, 3}, {2, 3}, OutputQuantity::kVelocity);
            }).find("mode 3 (47 Hz): damping ratio 0"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              modal_state_space({}, {1, 3}, {2, 3}, OutputQuantity::kVelocity);
            }).find("no modes"),
            std::string::npos);
  EXPECT_NE(
      modalab::test::error_message([] { output_quantity_from_string("jerk"); }).find("'jerk'"),
      std::string::npos);

  const control::StateSpace sys = modal_state_space(m, {1, 3}, {3, 3}, OutputQuantity::kVelocity);
  const signal::FrfSet frf = frfs_through_uff(sys, 0.05, 60, 11);
  ResonanceSearchOptions o;
  o.frequencies_hz = {75};
  EXPECT_NE(
      modalab::test::error_message([&] { resonances_from_frfs(frf, o); }).find("75 Hz is outside"),
      std::string::npos);
  o.frequencies_hz = {};
  o.band_hz = {30, 20};
  EXPECT_NE(modalab::test::error_message([&] { resonances_from_frfs(frf, o); }).find("band 30:20"),
            std::string::npos);
}

// ---- Actuator and sensor dynamics (core/reduction/channel_dynamics.h) ----------------------

// A second-order sensor f_s = 100 Hz, ζ_s = 0.1, unit DC gain, as a state-space model:
// ω_s²/(s² + 2ζ_sω_s s + ω_s²).
ChannelModel second_order_sensor(double fs = 100, double zs = 0.1) {
  const double ws = 2 * kPi * fs;
  ChannelModel s;
  s.ss.A = (Eigen::MatrixXd(2, 2) << 0, 1, -ws * ws, -2 * zs * ws).finished();
  s.ss.B = (Eigen::MatrixXd(2, 1) << 0, ws * ws).finished();
  s.ss.C = (Eigen::MatrixXd(1, 2) << 1, 0).finished();
  s.ss.D = Eigen::MatrixXd::Zero(1, 1);
  return s;
}
// A first-order actuator 1/(τs + 1) with its corner at fc Hz.
ChannelModel first_order_actuator(double fc = 20) {
  ChannelModel a;
  a.num = {1};
  a.den = {1 / (2 * kPi * fc), 1};
  return a;
}
ChannelDynamics side(std::vector<ChannelModel> m, const std::string& field) {
  ChannelDynamics d;
  d.channels = std::move(m);
  d.field = field;
  return d;
}

TEST(ChannelModel, ResponsesAndRealisationsMatchTheClosedForms) {
  const double tau = 1 / (2 * kPi * 20), ws = 2 * kPi * 100, zs = 0.1;
  const ChannelModel a = first_order_actuator(20), s = second_order_sensor(100, zs);
  ChannelModel biproper;  // (2s² + 3s + 5)/(s² + 4s + 8): D = 2, both numerator terms
  biproper.num = {2, 3, 5};
  biproper.den = {1, 4, 8};
  ChannelModel padded;  // leading zeros in num are dropped: 3/(2s + 6)
  padded.num = {0, 0, 3};
  padded.den = {2, 6};
  for (const ChannelModel* m : std::vector<const ChannelModel*>{&a, &s, &biproper, &padded})
    EXPECT_NO_THROW(m->validate("m"));
  for (double w : {0.0, 1.0, 62.8, 300.0, 1e4}) {
    const Cd jw(0, w);
    const Cd ea = 1.0 / (tau * jw + 1.0), es = ws * ws / (jw * jw + 2 * zs * ws * jw + ws * ws);
    const Cd eb = (2.0 * jw * jw + 3.0 * jw + 5.0) / (jw * jw + 4.0 * jw + 8.0),
             ep = 3.0 / (2.0 * jw + 6.0);
    EXPECT_LT(std::abs(a.response(w) - ea), 1e-14 * std::abs(ea)) << w;
    EXPECT_LT(std::abs(s.response(w) - es), 1e-12 * std::abs(es)) << w;
    EXPECT_LT(std::abs(biproper.response(w) - eb), 1e-14 * std::abs(eb)) << w;
    EXPECT_LT(std::abs(padded.response(w) - ep), 1e-14 * std::abs(ep)) << w;
    // The realisation has the same transfer function (the invariant of state_space()).
    for (const ChannelModel* m : std::vector<const ChannelModel*>{&a, &biproper, &padded}) {
      const Cd r = FrequencyResponse(m->state_space())(w)(0, 0);
      EXPECT_LT(std::abs(r - m->response(w)), 1e-12 * std::abs(m->response(w)))
          << m->describe() << " " << w;
    }
  }
  EXPECT_EQ(a.state_space().n(), 1);
  EXPECT_EQ(padded.state_space().n(), 1);
  EXPECT_DOUBLE_EQ(biproper.state_space().D(0, 0), 2.0);
}

TEST(ChannelModel, JointModelIsTheProductOfTheChannelsAndTheStructure) {
  // A 2-input, 3-output structure, one actuator model per input, one sensor model for all.
  const modal::ModalModel m = three_modes();
  control::StateSpace g = modal_state_space(m, {1, 3}, {3, 3}, OutputQuantity::kVelocity);
  const control::StateSpace g2 = modal_state_space(m, {2, 3}, {3, 3}, OutputQuantity::kVelocity);
  g.B.conservativeResize(Eigen::NoChange, 2);
  g.B.col(1) = g2.B.col(0);
  g.C = Eigen::MatrixXd::Random(3, 6);
  g.D = Eigen::MatrixXd::Zero(3, 2);
  g.inputs.clear();
  g.outputs.clear();
  const ChannelDynamics act = side({first_order_actuator(20), first_order_actuator(5)}, "act");
  const ChannelDynamics sen = side({second_order_sensor()}, "sen");
  const control::StateSpace j = joint_model(g, act, sen);
  EXPECT_EQ(j.n(), 6 + 2 + 3 * 2);
  const FrequencyResponse fg(g), fj(j);
  // Evaluating the n = 14-state joint model costs about n·ε·‖A‖/dist(jω, λ(A)) relative:
  // ‖A‖ ≈ ω_s² = 4e5 (the sensor's companion form), dist = ζω = 0.63 1/s at the 10 Hz
  // mode: 2e-9 (1.0e-9 is measured there; 1e-13 away from the modes).
  const double tol = 5e-9;
  for (double fh : {3.0, 10.0, 24.9, 47.0, 120.0}) {
    const double w = 2 * kPi * fh;
    Eigen::MatrixXcd expect = fg(w);
    for (int i = 0; i < 2; ++i) expect.col(i) *= act.channels[size_t(i)].response(w);
    expect *= sen.channels[0].response(w);
    EXPECT_LT((fj(w) - expect).norm(), tol * expect.norm()) << fh;
    // Removing the dynamics gives G back.
    const std::vector<double> ra = {1, 1}, rs = {1, 1, 1};
    EXPECT_LT((remove_channel_dynamics(fj(w), w, act, sen, ra, rs) - fg(w)).norm(),
              tol * fg(w).norm())
        << fh;
  }
}

// The issue's case: FRFs measured through a first-order actuator (corner 20 Hz) and a
// second-order sensor (100 Hz, ζ 0.1) on the three-mode structure, written to UFF 58 and
// read back. The joint indices rank mode 1 first (the actuator halves mode 3's response);
// the structure's own rank mode 3 first. Removing the channel dynamics line by line gives
// the structure's FRFs to the file's precision, so the recovered indices carry only the
// resonance estimator's error, which FrfResonances.IndicesFromMeasuredFrfsMatchTheExactModel
// measures on the same grid: ω 0.2 %, ζ 2 %, γ 1 %, cost 2 %.
TEST(ChannelDynamics, StructureIndicesRecoveredFromJointFrfsAndTheRankingChanges) {
  const modal::ModalModel m = three_modes();
  const control::StateSpace g = modal_state_space(m, {1, 3}, {3, -3}, OutputQuantity::kVelocity);
  const ChannelDynamics act = side({first_order_actuator(20)}, "--actuator-model");
  const ChannelDynamics sen = side({second_order_sensor()}, "--sensor-model");
  const control::StateSpace joint = joint_model(g, act, sen);
  const signal::FrfSet measured = frfs_through_uff(joint, 0.02, 80, 11);
  const signal::FrfSet structure = remove_channel_dynamics(measured, act, sen);

  std::vector<Resonance> rj, rs;
  for (const auto& r : resonances_from_frfs(measured)) rj.push_back(r.resonance);
  for (const auto& r : resonances_from_frfs(structure)) rs.push_back(r.resonance);
  ASSERT_EQ(rj.size(), 3u);
  ASSERT_EQ(rs.size(), 3u);
  const TestDataResult joint_td = test_data_indices(rj), struct_td = test_data_indices(rs);
  const TestDataResult exact = test_data_indices(resonances_from_model(g));
  for (size_t i = 0; i < 3; ++i) {
    const auto &a = struct_td.modes[i], &b = exact.modes[i];
    EXPECT_NEAR(a.resonance.omega, b.resonance.omega, 2e-3 * b.resonance.omega) << i;
    EXPECT_NEAR(a.resonance.zeta, b.resonance.zeta, 0.02 * b.resonance.zeta) << i;
    EXPECT_NEAR(a.hsv, b.hsv, 0.01 * b.hsv) << i;
    EXPECT_NEAR(a.cost, b.cost, 0.02 * b.cost) << i;
    // The joint γ is the structure's times |S||A| at the resonance (what was removed).
    const double w = b.resonance.omega;
    const double gain =
        std::abs(act.channels[0].response(w)) * std::abs(sen.channels[0].response(w));
    EXPECT_NEAR(joint_td.modes[i].hsv, gain * b.hsv, 0.01 * gain * b.hsv) << i;
    EXPECT_GT(std::abs(gain - 1), 0.05) << "the channel dynamics must matter at every mode";
    // The half-power ζ of the joint FRFs: the channels' magnitude slope moves it only at
    // second order in ζ (docs/reduction.md), so it stays within the estimator's 2 % too.
    EXPECT_NEAR(joint_td.modes[i].resonance.zeta, b.resonance.zeta, 0.02 * b.resonance.zeta) << i;
    std::printf(
        "mode %zu: %.3f Hz  gamma exact %.6g  recovered %+.2e  joint %.6g (|S||A| %.4f)  zeta "
        "exact %.5f  "
        "recovered %+.2e  joint %+.2e (relative)\n",
        i + 1, b.resonance.omega / (2 * kPi), b.hsv, a.hsv / b.hsv - 1, joint_td.modes[i].hsv, gain,
        b.resonance.zeta, a.resonance.zeta / b.resonance.zeta - 1,
        joint_td.modes[i].resonance.zeta / b.resonance.zeta - 1);
  }
  EXPECT_EQ(joint_td.rank_by_hsv, (std::vector<int>{0, 2, 1}));
  EXPECT_EQ(struct_td.rank_by_hsv, (std::vector<int>{2, 0, 1}));
  EXPECT_EQ(exact.rank_by_hsv, struct_td.rank_by_hsv);
  EXPECT_EQ(joint_td.rank_by_cost, (std::vector<int>{2, 0, 1}));
  EXPECT_EQ(struct_td.rank_by_cost, (std::vector<int>{2, 1, 0}));

  // Both sides of the exact model: the structure's 6 HSVs and the 9 of S·G·A.
  EXPECT_EQ(hankel_singular_values(g).hsv.size(), 6);
  EXPECT_EQ(hankel_singular_values(joint).hsv.size(), 9);
}

TEST(ChannelDynamicsBadInput, ErrorsNameTheFieldAndTheValue) {
  const auto parse = [](const std::string& t) {
    return channel_dynamics_from_json(t, "--actuator-model a.json");
  };
  EXPECT_NE(modalab::test::error_message([&] {
              parse(R"({"num": [1, 0, 0], "den": [1, 1]})");
            }).find("--actuator-model a.json: not proper"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              parse(R"({"num": [1], "den": [1, -2]})");
            }).find("is not stable"),
            std::string::npos);
  EXPECT_NE(
      modalab::test::error_message([&] { parse(R"({"num": [1], "den": [1, 0]})"); }).find("pole 0"),
      std::string::npos);  // integrator
  EXPECT_NE(modalab::test::error_message([&] {
              parse(R"({"A": [[0, 1], [4, -1]], "B": [[0], [1]], "C": [[1, 0]]})");
            }).find("is not stable"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              parse(R"({"num": [1], "den": [1, "x"]})");
            }).find("den[1] is not a number"),
            std::string::npos);
  EXPECT_NE(
      modalab::test::error_message([&] { parse(R"({"num": [1], "den": [0, 1]})"); }).find("den[0]"),
      std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              parse(R"({"num": [1], "den": [1, 1], "A": [[1]]})");
            }).find("not both"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              parse(R"({"A": [[-1, 0], [0, -2]], "B": [[1], [1], [1]], "C": [[1, 0]]})");
            }).find("B"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] {
              parse(R"({"A": [[-1]], "B": [[1, 1]], "C": [[1]], "D": [[0, 0]]})");
            }).find("2 inputs"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message([&] { parse("[1, 2]"); }).find("not a JSON object"),
            std::string::npos);
  // An order beyond any real channel's (a fuzz input of thousands of coefficients spent
  // over 10 s in the stability check): refused before it, naming the limit.
  std::string den = "[1";
  for (int k = 0; k < 65; ++k) den += ", 1";
  EXPECT_NE(modalab::test::error_message([&] {
              parse(R"({"num": [1], "den": )" + den + "]}");
            }).find("the order of den is 65, more than the limit of 64"),
            std::string::npos);
  ChannelModel nan_model = first_order_actuator();
  nan_model.den[1] = NAN;
  EXPECT_NE(modalab::test::error_message([&] {
              nan_model.validate("--sensor-model s.json");
            }).find("--sensor-model s.json: den[1] is not finite"),
            std::string::npos);
  EXPECT_NE(
      modalab::test::error_message([&] {
        parse(
            R"({"channels": [{"num": [1], "den": [1, 1]}, {"num": [1], "den": [1]}, {"num": [1, 2, 3], "den": [1, 1]}]})");
      }).find("channels[2]: not proper"),
      std::string::npos);

  // Two models for a one-input structure: a dimension mismatch naming both counts.
  const modal::ModalModel m = three_modes();
  const control::StateSpace g = modal_state_space(m, {1, 3}, {3, 3}, OutputQuantity::kVelocity);
  const ChannelDynamics two =
      side({first_order_actuator(), first_order_actuator()}, "--actuator-model a.json");
  EXPECT_NE(modalab::test::error_message([&] {
              joint_model(g, two, {});
            }).find("2 channel models for 1 inputs"),
            std::string::npos);

  // A sensor with a zero at 25 Hz (s² + ω0²)/(s + ω0)²: dividing by it at the 25 Hz line
  // blows up; the error names the field, the zero and the frequency.
  const double w0 = 2 * kPi * 25;
  ChannelModel notch;
  notch.num = {1, 0, w0 * w0};
  notch.den = {1, 2 * w0, w0 * w0};
  const signal::FrfSet frf = frfs_through_uff(g, 0.5, 40, 11);  // lines at 0.5, 1, ..., 25, ...
  const std::string e = modalab::test::error_message(
      [&] { remove_channel_dynamics(frf, {}, side({notch}, "--sensor-model n.json")); });
  EXPECT_NE(e.find("--sensor-model n.json (channel 1)"), std::string::npos) << e;
  EXPECT_NE(e.find("at 25 Hz"), std::string::npos) << e;
  EXPECT_NE(e.find("a zero of the channel"), std::string::npos) << e;
}

// Held-out case (issue 13, finding 3): the receptance of 21 lightly damped modes
// (ζ = 0.005) with residues of random sign, written here term by term, on lines spaced
// ζω₁/5 (10 lines across the first half-power band). Between two modes of opposite sign
// the sum of the neighbours' tails can make a local maximum of |H| whose "half-power
// band" resolves (it was listed as a 22nd resonance with ζ = 0.07, |H| 70 times below
// its neighbours). A pole turns the phase by 90° across its half-power band; such a bump
// barely turns it: every true mode is found, and nothing else.
TEST(FrfResonances, APeakWithoutAPoleIsNotAResonance) {
  const int modes = 21;
  const double zeta = 0.005, f1 = 2.0;
  // Seed 50 of this generator has such a bump at 9.93 Hz (22 peaks; 1 in 8 seeds has one).
  std::mt19937_64 rng(50);
  std::uniform_real_distribution<double> spread(0.85, 1.15), magnitude(0.3, 1.0);
  std::vector<double> fr(modes), residue(modes);
  for (int r = 0; r < modes; ++r) {
    // 0.47-0.63 f1 apart: the half-power bands (at most 0.25 Hz wide) never overlap.
    fr[size_t(r)] = r == 0 ? f1 : fr[size_t(r - 1)] + 0.55 * f1 * spread(rng);
    residue[size_t(r)] = magnitude(rng) * (rng() % 2 ? 1.0 : -1.0);
  }
  const double df = zeta * f1 / 5;  // ζω₁/5 in Hz
  signal::FrfSet frf;
  frf.type = signal::FrfType::kReceptance;
  frf.outputs = {{1, 3}};
  frf.inputs = {{2, 3}};
  const int lines = int(std::ceil(1.05 * fr.back() / df));
  frf.frequency_hz = Eigen::VectorXd::LinSpaced(lines, df, df * lines);
  frf.data.resize(lines, 1);
  for (int k = 0; k < lines; ++k) {
    const double w = 2 * kPi * frf.frequency_hz(k);
    Cd h = 0;
    for (int r = 0; r < modes; ++r) {
      const double wr = 2 * kPi * fr[size_t(r)];
      h += residue[size_t(r)] / Cd(wr * wr - w * w, 2 * zeta * wr * w);
    }
    frf.data(k, 0) = h;
  }
  // Without the phase evidence, the trap is there: more peaks than modes.
  ResonanceSearchOptions off;
  off.min_phase_turn_deg = 0;
  const auto naive = resonances_from_frfs(frf, off);
  ASSERT_GT(naive.size(), size_t(modes)) << "the case lost its bump between opposite-sign modes";
  std::vector<RejectedPeak> rejected;
  const auto found = resonances_from_frfs(frf, {}, &rejected);
  ASSERT_EQ(found.size(), size_t(modes));
  // Each mode is found once: its true frequency lies inside the half-power band of the
  // resonance found for it. The half-power ζ itself is only as good as the method: the
  // neighbours' tails tilt a weak mode's band (residues differ up to 3.3×), measured up
  // to 19 % here, so 25 %.
  for (int r = 0; r < modes; ++r) {
    const FrfResonance& f = found[size_t(r)];
    std::printf(
        "  mode %2d %8.4f Hz: found %8.4f Hz (band %.4f-%.4f), zeta %+.1f %%, phase turn %.1f "
        "deg\n",
        r + 1, fr[size_t(r)], f.frequency_hz, f.lower_hz, f.upper_hz,
        100 * (f.resonance.zeta / zeta - 1), f.phase_turn_deg);
    EXPECT_GE(fr[size_t(r)], f.lower_hz) << "mode " << r + 1;
    EXPECT_LE(fr[size_t(r)], f.upper_hz) << "mode " << r + 1;
    EXPECT_NEAR(f.resonance.zeta, zeta, 0.25 * zeta) << "mode " << r + 1;
  }
  ASSERT_EQ(rejected.size(), naive.size() - size_t(modes));
  for (const RejectedPeak& p : rejected) {
    EXPECT_LT(p.phase_turn_deg, 45) << p.frequency_hz;
    EXPECT_GT(p.apparent_damping_ratio, 4 * zeta) << p.frequency_hz;  // a wide, low bump
    EXPECT_NE(p.reason.find("no pole: the phase turns"), std::string::npos) << p.reason;
    // It lies between two modes whose residues have opposite signs.
    const auto above = std::upper_bound(fr.begin(), fr.end(), p.frequency_hz);
    ASSERT_TRUE(above != fr.begin() && above != fr.end()) << p.frequency_hz;
    const size_t hi = size_t(above - fr.begin());
    EXPECT_LT(residue[hi - 1] * residue[hi], 0) << p.frequency_hz;
  }
  // What the check rests on: a mode's phase turns by 90° across its half-power band
  // (within a few degrees: the neighbours' tails add a slowly turning background).
  for (const auto& r : found) EXPECT_NEAR(r.phase_turn_deg, 90, 8) << r.frequency_hz;
  ResonanceSearchOptions bad;
  bad.min_phase_turn_deg = 90;
  EXPECT_THROW(resonances_from_frfs(frf, bad), std::invalid_argument);
  bad.min_phase_turn_deg = -1;
  EXPECT_THROW(resonances_from_frfs(frf, bad), std::invalid_argument);
}

}  // namespace
}  // namespace modalab::core::reduction
