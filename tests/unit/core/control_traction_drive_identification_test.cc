// Grey-box identification of the traction-drive joint
// (core/control/traction_drive_identification.h) from runs of the simulated rig (core/sim/rig.h,
// "traction-drive"): the rig is ZOH-exact, so a correct model reproduces its noise-free samples to
// their float32 rounding.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <numbers>

#include "core/control/traction_drive_identification.h"
#include "core/sim/rig.h"
#include "tests/support/error_message.h"

using namespace modalab::core;
using namespace modalab::core::control;

namespace {

// `seconds` of a rig run at its default 2048 Hz, as a service would read it from the store.
io::TimeHistory rig_run(const std::string& rig, double noise_percent, double seconds,
                        uint64_t seed = 1) {
  sim::RigOptions o;
  o.noise_percent = noise_percent;
  o.seed = seed;
  io::TimeHistory h = sim::record_time_history(*sim::make_rig(rig, o), seconds);
  h.spec.run_id = "td" + std::to_string(seed);
  return h;
}

// The parameter set the rig runs with, as the identification sees it.
std::array<double, 7> values_of(const TractionDriveEquivalent& e) {
  return {e.J1eq, e.Jroll, e.Jpitch, e.b1eq, e.broll, e.bpitch, e.K};
}

// Flexible poles of a model (positive imaginary part), by increasing frequency.
std::vector<std::complex<double>> flexible(const Eigen::VectorXcd& ev) {
  std::vector<std::complex<double>> v;
  for (auto l : ev)
    if (l.imag() > 1) v.push_back(l);
  std::sort(v.begin(), v.end(), [](auto a, auto b) { return a.imag() < b.imag(); });
  return v;
}

void print(const JointIdentificationResult& r, const TractionDriveEquivalent& truth) {
  const auto t = values_of(truth);
  for (size_t i = 0; i < 7; ++i) {
    const IdentifiedValue& v = r.values[i];
    std::cout << "  " << v.name << " = " << v.value << " ± " << v.std << " " << v.unit << "  (rig "
              << t[i] << ", error " << 100 * (v.value - t[i]) / t[i] << " %, "
              << (v.value - t[i]) / v.std << " σ)\n";
  }
  std::cout << "  " << r.summary.rounds << " rounds, " << r.summary.iterations << " iterations, "
            << r.summary.seconds << " s, torque noise " << r.summary.motor_torque_noise << " "
            << r.summary.motor_torque_noise_std << " N*m, whiteness "
            << r.summary.innovation_autocorrelation << ": " << r.summary.termination << "\n";
  for (const auto& w : r.warnings) std::cout << "  warning: " << w << "\n";
}

// Identifies `d` with `o`, started 30 % off `truth` (offset_start: both flexible
// frequencies off too, a start from which output error alone would not converge), and
// prints the result against `truth`.
JointIdentificationResult identify_from_thirty_percent_off(const JointTestData& d,
                                                           const TractionDriveEquivalent& truth,
                                                           JointIdentificationOptions o = {}) {
  o.start = offset_start(truth, 0.3);
  JointIdentificationResult r = identify_traction_drive(d, o);
  print(r, truth);
  return r;
}

// The JSON modalab-servod answers an "identify" request with (and `modalab servo identify`
// prints): the identification's own numbers, under the names the document promises.
TEST(JointIdentificationJson, CarriesTheIdentificationsNumbersUnderTheirNames) {
  const io::TimeHistory h = rig_run("traction-drive", 0.5, 2.0);
  const JointIdentificationResult r = identify_traction_drive(joint_test_data(h, "td1"));
  const nlohmann::json j = identify_joint_json(h, "td1", {{"run_id", "td1"}});
  EXPECT_EQ(j["run_id"], "td1");
  ASSERT_EQ(j["parameters"].size(), r.values.size());
  for (size_t k = 0; k < r.values.size(); ++k) {
    const auto& p = j["parameters"][k];
    EXPECT_EQ(p["name"], r.values[k].name);
    EXPECT_EQ(p["unit"], r.values[k].unit);
    // The same run identified twice: the same numbers (deterministic, single-threaded).
    EXPECT_NEAR(p["value"].get<double>(), r.values[k].value, 1e-9 * std::abs(r.values[k].value));
    EXPECT_NEAR(p["start"].get<double>(), r.values[k].start, 1e-12 * std::abs(r.values[k].start));
  }
  ASSERT_EQ(j["eigenvalues"].size(), size_t(r.eigenvalues.size()));
  EXPECT_EQ(j["summary"]["samples"], h.samples[0].size());
  EXPECT_EQ(j["summary"]["sample_rate_hz"], 2048);
  EXPECT_EQ(j["summary"]["used_encoders"], false);
  EXPECT_EQ(j["summary"]["converged"], r.summary.converged);
  EXPECT_EQ(j["residuals"].size(), r.residuals.size());
}

TEST(JointIdentificationJson, BadOptionsAreNamed) {
  const io::TimeHistory h = rig_run("traction-drive", 0, 1.0);
  const std::string typed =
      "identify request: 'use_encoders' must be true/false and 'max_rounds' an integer";
  EXPECT_EQ(modalab::test::error_message([&] {
              identify_joint_json(h, "td1", {{"max_rounds", "x"}});
            }),
            typed);
  EXPECT_EQ(modalab::test::error_message([&] {
              identify_joint_json(h, "td1", {{"use_encoders", 1}});
            }),
            typed);
  io::TimeHistory missing = h;  // without the T1 roller torque
  missing.spec.channels.erase(missing.spec.channels.begin() + 8);
  missing.samples.erase(missing.samples.begin() + 8);
  const std::string m = modalab::test::error_message(
      [&] { identify_joint_json(missing, "td1", nlohmann::json::object()); });
  EXPECT_NE(m.find("td1"), std::string::npos) << m;
  EXPECT_NE(m.find("no roller torque T1 channel"), std::string::npos) << m;
}

}  // namespace

TEST(JointIdentification, EquivalentModelIsTheTractionDriveModel) {
  // traction_drive_model is built from the equivalent parameters: the same matrices bit
  // for bit, with and without the cross inertia.
  for (double Jc : {0.0, 0.4e-3}) {
    TractionDriveParameters p;
    p.Jc = Jc;
    p.J51 = 4.1e-3;  // J3eq of either sign
    const TractionDriveEquivalent e = equivalent_parameters(p);
    const StateSpace a = traction_drive_model(p), b = equivalent_traction_drive_model(e);
    EXPECT_EQ(a.A, b.A);
    EXPECT_EQ(a.B, b.B);
    EXPECT_EQ(a.C, b.C);
    EXPECT_NEAR(e.J2eq(), p.J3 + p.J4 / (p.n1 * p.n1) + (p.J51 + p.J52 + p.J6) / (4 * p.n1 * p.n1),
                1e-18);
    EXPECT_NEAR(e.J3eq(), (p.J52 + p.J6 - p.J51) / (4 * p.n1 * p.n1), 1e-18);
    EXPECT_NEAR(e.b3eq(), (p.b52 + p.b6 - p.b51) / (4 * p.n1 * p.n1),
                1e-15 * e.b2eq());  // a difference
  }
  // Two different sets of individual inertias with the same equivalents give the same
  // model: the reason only the equivalents are identified.
  TractionDriveParameters p, q;
  q.J1 = p.J1 - 0.1e-3;
  q.J2 = p.J2 + 0.1e-3 * p.nR * p.nR;  // J1eq = J1 + J2/nR² unchanged
  q.J3 = p.J3 - 0.1e-3;
  q.J4 = p.J4 + 0.1e-3 * p.n1 * p.n1;  // J2eq = J3 + J4/n1² + ... unchanged
  const Eigen::MatrixXd Ap = traction_drive_model(p).A, Aq = traction_drive_model(q).A;
  EXPECT_LT((Ap - Aq).norm(), 1e-13 * Ap.norm());
  TractionDriveEquivalent bad = equivalent_parameters(p);
  bad.Jroll = -1;
  EXPECT_THROW(equivalent_traction_drive_model(bad), std::invalid_argument);
}

TEST(JointIdentification, FindsTheChannelsOfARigRun) {
  const io::TimeHistory h = rig_run("traction-drive", 0, 1.0);
  const JointTestData d = joint_test_data(h);
  EXPECT_EQ(d.run, "td1");
  EXPECT_EQ(d.sample_rate_hz, 2048);
  ASSERT_EQ(d.samples(), 2048);
  ASSERT_TRUE(d.has_encoders());
  // Rig channel order: Tm1 Tm2 θ1 θ2 ψ φ θ̇1 θ̇2 T1 T2.
  EXPECT_EQ(d.motor_torque(1, 100), double(h.samples[1][100]));
  EXPECT_EQ(d.encoder(2, 700), double(h.samples[4][700]));
  EXPECT_EQ(d.tacho(0, 5), double(h.samples[6][5]));
  EXPECT_EQ(d.roller_torque(1, 2047), double(h.samples[9][2047]));
  EXPECT_EQ(d.counts_per_rev[3], 4096u);
  // Without encoders the run is still usable (they are optional as a set).
  io::TimeHistory no_enc = h;
  for (int c = 5; c >= 2; --c) {
    no_enc.spec.channels.erase(no_enc.spec.channels.begin() + c);
    no_enc.samples.erase(no_enc.samples.begin() + c);
  }
  EXPECT_FALSE(joint_test_data(no_enc).has_encoders());
}

TEST(JointIdentification, OffsetStartIsFractionOffEveryParameter) {
  TractionDriveParameters p;
  p.Jc = 0.4e-3;  // a Jceq to see held
  const TractionDriveEquivalent e = equivalent_parameters(p);
  const TractionDriveEquivalent s = offset_start(e, 0.3);
  EXPECT_DOUBLE_EQ(s.J1eq, 1.3 * e.J1eq);
  EXPECT_DOUBLE_EQ(s.Jroll, 0.7 * e.Jroll);
  EXPECT_DOUBLE_EQ(s.Jpitch, 0.7 * e.Jpitch);
  EXPECT_DOUBLE_EQ(s.b1eq, 0.7 * e.b1eq);
  EXPECT_DOUBLE_EQ(s.broll, 1.3 * e.broll);
  EXPECT_DOUBLE_EQ(s.bpitch, 1.3 * e.bpitch);
  EXPECT_DOUBLE_EQ(s.K, 1.3 * e.K);
  EXPECT_EQ(s.Jceq, e.Jceq);
  EXPECT_EQ(s.nR, e.nR);
  EXPECT_EQ(s.n1, e.n1);
  // Fraction 0: the parameters themselves.
  const TractionDriveEquivalent same = offset_start(e, 0);
  EXPECT_EQ(values_of(same), values_of(e));
  EXPECT_EQ(same.Jceq, e.Jceq);
  // Outside [0, 1): named, with the value.
  const std::pair<double, std::string> bad[] = {{-0.1, "-0.1"}, {1.0, "1"}, {NAN, "nan"}};
  for (const auto& [fraction, shown] : bad) {
    try {
      offset_start(e, fraction);
      ADD_FAILURE() << "no exception for fraction " << shown;
    } catch (const std::invalid_argument& ex) {
      EXPECT_NE(std::string(ex.what()).find("fraction must be in [0, 1), is " + shown),
                std::string::npos)
          << ex.what();
    }
  }
}

TEST(JointIdentification, NoiseFreeRunFromThirtyPercentOff) {
  // The rig with no added noise (its encoders are quantised, but the identification does
  // not use them by default). The only error left in the data is float32 rounding (3e-8
  // of each sample), so the parameters come back to about that: the inertias and K, tied
  // to the flexible frequencies that 10 s of 108 Hz oscillation pin down, to ~1e-8; the
  // damping constants (decay times 13-40 s, longer than the run) to ~3e-7.
  const TractionDriveEquivalent truth = equivalent_parameters({});
  const JointTestData d = joint_test_data(rig_run("traction-drive", 0, 10));
  const JointIdentificationResult r = identify_from_thirty_percent_off(d, truth);
  EXPECT_TRUE(r.summary.converged) << r.summary.termination;
  EXPECT_GE(r.summary.rounds, 3);
  EXPECT_GT(r.summary.iterations, 0);
  const auto t = values_of(truth), start = values_of(offset_start(truth, 0.3));
  for (size_t i = 0; i < 7; ++i) {
    const double tol = (i >= 3 && i <= 5) ? 3e-6 : 1e-7;
    EXPECT_NEAR(r.values[i].value / t[i], 1.0, tol) << r.values[i].name;
    EXPECT_LT(r.values[i].std, 1e-6 * r.values[i].value) << r.values[i].name;
    EXPECT_DOUBLE_EQ(r.values[i].start, start[i]);
  }
  EXPECT_NEAR(r.value("J3eq").value, truth.J3eq(), 1e-7 * truth.J2eq());
  EXPECT_NEAR(r.value("b3eq").value, truth.b3eq(), 3e-6 * truth.b2eq());
  // Eigenvalues: the rig's to the same accuracy; the start's are far off.
  const auto rig = flexible(
      Eigen::EigenSolver<Eigen::MatrixXd>(equivalent_traction_drive_model(truth).A).eigenvalues());
  const auto id = flexible(r.eigenvalues), st = flexible(r.start_eigenvalues);
  ASSERT_EQ(id.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_NEAR(id[i].imag(), rig[i].imag(), 1e-7 * rig[i].imag());
    EXPECT_NEAR(id[i].real(), rig[i].real(), 1e-5 * std::abs(rig[i].real()));
    EXPECT_GT(std::abs(st[i].imag() - rig[i].imag()), 100);
  }
  // The innovations are white (the float32 rounding is all that is left).
  EXPECT_LT(r.summary.innovation_autocorrelation, 0.1);
}

TEST(JointIdentification, NoisyRigAcceptance) {
  // The issue's acceptance run: the rig's 4096-count encoders plus 2 % noise on every other
  // channel — including the recorded motor torques, which enter the model as process noise.
  // The inertias and K come within 2 % (in fact ~0.3 %); the damping constants cannot: 2 %
  // torque noise over 10 s leaves them 3-9 % uncertain (1-σ; docs/servo.md has the Monte
  // Carlo), so for them the test asserts what the physics allows — the rig's value within
  // 3σ of the estimate, and the uncertainty itself.
  const TractionDriveEquivalent truth = equivalent_parameters({});
  const JointTestData d = joint_test_data(rig_run("traction-drive", 2, 10));
  const JointIdentificationResult r = identify_from_thirty_percent_off(d, truth);
  EXPECT_TRUE(r.summary.converged) << r.summary.termination;
  EXPECT_EQ(r.summary.motor_torque_noise, "estimated");
  // σu: the rig's 2 % of the 0.01 N*m torques.
  EXPECT_NEAR(r.summary.motor_torque_noise_std, 2e-4, 0.2e-4);
  const auto t = values_of(truth);
  for (size_t i = 0; i < 7; ++i) {
    const IdentifiedValue& v = r.values[i];
    EXPECT_LT(std::abs(v.value - t[i]), 3 * v.std) << v.name;
    if (i < 3 || i == 6) {
      EXPECT_NEAR(v.value / t[i], 1.0, 0.02) << v.name;
    }
  }
  EXPECT_LT(r.value("b1eq").std / t[3], 0.05);
  EXPECT_LT(r.value("broll").std / t[4], 0.15);
  EXPECT_LT(r.value("bpitch").std / t[5], 0.12);
  // Eigenvalues: the flexible frequencies to 0.01 %, their decay rates (−broll/2Jroll and
  // −bpitch/2Jpitch, about) as well as the damping constants; the rigid-body poles
  // (−b1eq/J1eq) likewise.
  const auto rig_all =
      Eigen::EigenSolver<Eigen::MatrixXd>(equivalent_traction_drive_model(truth).A).eigenvalues();
  const auto rig = flexible(rig_all), id = flexible(r.eigenvalues);
  ASSERT_EQ(id.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    std::cout << "  flexible: " << id[i] << " (rig " << rig[i] << ")\n";
    EXPECT_NEAR(id[i].imag(), rig[i].imag(), 1e-4 * rig[i].imag());
    EXPECT_NEAR(id[i].real(), rig[i].real(), 0.3 * std::abs(rig[i].real()));
  }
  const double rigid = -truth.b1eq / truth.J1eq;  // −0.0750 /s, twice
  int near = 0;
  for (auto l : r.eigenvalues)
    if (std::abs(l.imag()) < 1e-9 && l.real() < -1e-3) {
      EXPECT_NEAR(l.real(), rigid, 0.1 * std::abs(rigid));
      ++near;
    }
  EXPECT_EQ(near, 2);
  // The noise model fits: white innovations, noise levels at the rig's 2 %.
  EXPECT_LT(r.summary.innovation_autocorrelation, 0.05);
  ASSERT_EQ(r.residuals.size(), 2u);
  EXPECT_NEAR(r.residuals[0].innovation_rms / r.residuals[0].noise_std, 1.0, 0.05);
}

TEST(JointIdentification, SensorNoiseOnlyMeetsTwoPercent) {
  // The same run when the motor torques are the drive's commands (exact: the noise-free
  // rig's torque channels, same seed) and only the sensors are noisy (2 %, encoders
  // quantised). Then every parameter, damping included, comes within 2 % (in fact
  // ~0.2 %), the rig's value within 3σ.
  const TractionDriveEquivalent truth = equivalent_parameters({});
  JointTestData d = joint_test_data(rig_run("traction-drive", 2, 10));
  const JointTestData clean = joint_test_data(rig_run("traction-drive", 0, 10));
  ASSERT_LT((d.motor_torque - clean.motor_torque).norm(), 0.05 * clean.motor_torque.norm());
  d.motor_torque = clean.motor_torque;
  JointIdentificationOptions o;
  o.motor_torque_noise_std = 0;  // known: commands
  const JointIdentificationResult r = identify_from_thirty_percent_off(d, truth, o);
  EXPECT_TRUE(r.summary.converged) << r.summary.termination;
  EXPECT_EQ(r.summary.motor_torque_noise, "given");
  const auto t = values_of(truth);
  for (size_t i = 0; i < 7; ++i) {
    const IdentifiedValue& v = r.values[i];
    EXPECT_NEAR(v.value / t[i], 1.0, 0.02) << v.name;
    EXPECT_LT(std::abs(v.value - t[i]), 3 * v.std) << v.name;
  }
  const auto rig = flexible(
      Eigen::EigenSolver<Eigen::MatrixXd>(equivalent_traction_drive_model(truth).A).eigenvalues());
  const auto id = flexible(r.eigenvalues);
  for (size_t i = 0; i < 2; ++i) {
    EXPECT_NEAR(id[i].imag(), rig[i].imag(), 2e-5 * rig[i].imag());
    EXPECT_NEAR(id[i].real(), rig[i].real(), 0.02 * std::abs(rig[i].real()));
  }
}

TEST(JointIdentification, ExactTorquesNeedNotBeDeclared) {
  // With the torque noise left to be estimated on exact torques, it is found negligible
  // and taken as none; the uncertainties are then those of the noise given as 0. A
  // shorter run (4 s, 1 % sensor noise) keeps the test quick.
  const TractionDriveEquivalent truth = equivalent_parameters({});
  JointTestData d = joint_test_data(rig_run("traction-drive", 1, 4, 3));
  d.motor_torque = joint_test_data(rig_run("traction-drive", 0, 4, 3)).motor_torque;
  const JointIdentificationResult r = identify_from_thirty_percent_off(d, truth);
  EXPECT_EQ(r.summary.motor_torque_noise_std, 0.0) << r.summary.motor_torque_noise;
  EXPECT_EQ(r.summary.motor_torque_noise.rfind("none", 0), 0u) << r.summary.motor_torque_noise;
  const auto t = values_of(truth);
  for (size_t i = 0; i < 7; ++i)
    EXPECT_LT(std::abs(r.values[i].value - t[i]), 3 * r.values[i].std) << r.values[i].name;
}

TEST(JointIdentification, SoftRollersRigFile) {
  // A rig file with K = 21 N*m/rad (the note's "stiffness decreased by a factor of 10"),
  // 1 % noise, identified from the note's nominal parameters (K = 210: the flexible
  // frequencies start √10 too high). The note's eigenvalues for this case: −0.03 ± j214.12,
  // −0.02 ± j208.55 (two decimals).
  const auto dir = std::filesystem::temp_directory_path() / "modalab_identification_test";
  std::filesystem::create_directories(dir);
  const auto file = dir / "soft-rollers.json";
  std::ofstream(file) << R"({"type": "traction-drive", "parameters": {"K": 21.0}})";
  TractionDriveParameters p;
  p.K = 21;
  const TractionDriveEquivalent truth = equivalent_parameters(p);
  const JointTestData d = joint_test_data(rig_run(file.string(), 1, 10));
  const JointIdentificationResult r = identify_traction_drive(d);  // nominal start
  print(r, truth);
  EXPECT_TRUE(r.summary.converged) << r.summary.termination;
  const IdentifiedValue& K = r.value("K");
  EXPECT_DOUBLE_EQ(K.start, 210);
  EXPECT_NEAR(K.value, 21, 0.005 * 21);
  EXPECT_LT(std::abs(K.value - 21), 3 * K.std);
  const auto id = flexible(r.eigenvalues);
  ASSERT_EQ(id.size(), 2u);
  std::cout << "  flexible: " << id[0] << ", " << id[1] << "\n";
  EXPECT_NEAR(id[1].imag(), 214.12, 0.01);
  EXPECT_NEAR(id[0].imag(), 208.55, 0.01);
  EXPECT_NEAR(id[1].real(), -0.03, 0.01);
  EXPECT_NEAR(id[0].real(), -0.02, 0.01);
  std::filesystem::remove_all(dir);
}

TEST(JointIdentification, BadInputIsNamed) {
  auto message = [](auto&& f) { return modalab::test::error_message([&] { f(); }); };
  const io::TimeHistory h = rig_run("traction-drive", 0, 1.0);
  // A missing channel.
  io::TimeHistory missing = h;
  missing.spec.channels.erase(missing.spec.channels.begin() + 8);  // T1 roller torque
  missing.samples.erase(missing.samples.begin() + 8);
  EXPECT_NE(message([&] { joint_test_data(missing); }).find("no roller torque T1 channel"),
            std::string::npos)
      << message([&] { joint_test_data(missing); });
  // Three of the four encoders.
  io::TimeHistory three = h;
  three.spec.channels.erase(three.spec.channels.begin() + 4);  // psi
  three.samples.erase(three.samples.begin() + 4);
  EXPECT_NE(message([&] { joint_test_data(three); }).find("no encoder psi"), std::string::npos);
  // A NaN, named with its signal and sample.
  io::TimeHistory nan = h;
  nan.samples[7][123] = NAN;  // theta2 tacho
  const std::string m_nan = message([&] { joint_test_data(nan); });
  EXPECT_NE(m_nan.find("theta2 tacho sample 123 is nan"), std::string::npos) << m_nan;
  EXPECT_NE(m_nan.find("td1"), std::string::npos) << m_nan;
  // Too short.
  const JointTestData ok = joint_test_data(h);
  JointTestData shorty = ok;
  shorty.motor_torque = ok.motor_torque.leftCols(500);
  shorty.tacho = ok.tacho.leftCols(500);
  shorty.roller_torque = ok.roller_torque.leftCols(500);
  shorty.encoder = ok.encoder.leftCols(500);
  const std::string m_short = message([&] { identify_traction_drive(shorty); });
  EXPECT_NE(m_short.find("too short: 500 samples"), std::string::npos) << m_short;
  // Lengths that differ, a bad sample rate, one too low for the start model.
  JointTestData ragged = ok;
  ragged.tacho = ok.tacho.leftCols(2000);
  EXPECT_NE(message([&] { ragged.validate(); }).find("differ in length"), std::string::npos);
  JointTestData rate = ok;
  rate.sample_rate_hz = 0;
  EXPECT_NE(message([&] { identify_traction_drive(rate); }).find("sample rate must be positive"),
            std::string::npos);
  rate.sample_rate_hz = 200;  // Nyquist 100 Hz, below the 108 Hz roll mode
  EXPECT_NE(message([&] { identify_traction_drive(rate); }).find("below twice the start model"),
            std::string::npos)
      << message([&] { identify_traction_drive(rate); });
  // Options.
  JointIdentificationOptions o;
  o.max_iterations = 0;
  EXPECT_NE(message([&] { identify_traction_drive(ok, o); }).find("max_iterations"),
            std::string::npos);
  o = {};
  o.start = equivalent_parameters({});
  o.start->broll = 0;
  EXPECT_NE(message([&] { o.validate(); }).find("damping must be positive"), std::string::npos);
  o = {};
  o.use_encoders = true;
  io::TimeHistory no_enc = h;
  for (int c = 5; c >= 2; --c) {
    no_enc.spec.channels.erase(no_enc.spec.channels.begin() + c);
    no_enc.samples.erase(no_enc.samples.begin() + c);
  }
  EXPECT_NE(
      message([&] { identify_traction_drive(joint_test_data(no_enc), o); }).find("no encoders"),
      std::string::npos);
  // A run that excites nothing.
  JointTestData quiet = ok;
  quiet.motor_torque.setZero();
  EXPECT_NE(message([&] { identify_traction_drive(quiet); }).find("Tm1 is zero throughout"),
            std::string::npos);
}
