// Test-data sources for reduction (core/reduction/test_data.h): the modal state-space model
// of measured modes, FRFs read from UFF 58, resonances of measured FRFs and the note's
// indices from them, against the exact model.
#include "core/reduction/test_data.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <unistd.h>

#include "core/io/uff.h"
#include "core/reduction/balanced.h"
#include "core/reduction/modal.h"

namespace modalab::core::reduction {
namespace {
constexpr double kPi = 3.14159265358979323846;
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
  for (OutputQuantity q : {OutputQuantity::kDisplacement, OutputQuantity::kVelocity, OutputQuantity::kAcceleration}) {
    // Actuator at 1:+Z, sensor at 3:-Z (the opposite sense negates the shape component).
    const control::StateSpace sys = modal_state_space(m, {1, 3}, {3, -3}, q);
    ASSERT_EQ(sys.n(), 6);
    EXPECT_NO_THROW(modal_blocks(sys.A));
    const FrequencyResponse g(sys);
    for (double fh : {1.0, 9.9, 10.0, 30.0, 47.2, 200.0}) {
      const double w = 2 * kPi * fh;
      const Cd jw(0, w), p = q == OutputQuantity::kDisplacement ? 1.0 : q == OutputQuantity::kVelocity ? jw : jw * jw;
      const Cd expect = -p * receptance(m, 0, 2, w);
      EXPECT_LT(std::abs(g(w)(0, 0) - expect), 1e-10 * std::abs(expect)) << to_string(q) << " " << fh << " Hz";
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
  const HsvResult h1 = hankel_singular_values(modal_state_space(m, {5, 1}, {6, 2}, OutputQuantity::kVelocity));
  EXPECT_NEAR(h1.hsv(0), 4 * gamma, 1e-10 * gamma);
}

// The FRF matrix of `sys` (1×1) as a UFF 58 file, read back as an FrfSet.
signal::FrfSet frfs_through_uff(const control::StateSpace& sys, double df, double f_max, int spec_type) {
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
  const auto file = std::filesystem::temp_directory_path() / ("reduction_frf_" + std::to_string(::getpid()) + ".uff");
  io::write_uff(file, uff);
  const signal::FrfSet set = frf_set_from_uff(io::read_uff(file), file);
  std::filesystem::remove(file);
  return set;
}

TEST(FrfResonances, IndicesFromMeasuredFrfsMatchTheExactModel) {
  const modal::ModalModel m = three_modes();
  for (OutputQuantity q : {OutputQuantity::kDisplacement, OutputQuantity::kVelocity}) {
    const control::StateSpace sys = modal_state_space(m, {1, 3}, {3, -3}, q);
    const signal::FrfSet frf = frfs_through_uff(sys, 0.02, 80, q == OutputQuantity::kVelocity ? 11 : 8);
    ASSERT_EQ(frf.outputs.size(), 1u);
    EXPECT_EQ(frf.outputs[0], (modal::Dof{3, -3}));
    EXPECT_EQ(frf.inputs[0], (modal::Dof{1, 3}));
    EXPECT_EQ(frf.type, q == OutputQuantity::kVelocity ? signal::FrfType::kMobility : signal::FrfType::kReceptance);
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
    for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(given[size_t(i)].frequency_hz, found[size_t(i)].frequency_hz);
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
  auto msg = [](const auto& fn) {
    try {
      fn();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_NE(msg([&] { modal_state_space(m, {9, 3}, {1, 3}, OutputQuantity::kVelocity); }).find("actuator DOF 9:+Z"),
            std::string::npos);
  EXPECT_NE(msg([&] { modal_state_space(m, {1, 3}, {2, 1}, OutputQuantity::kVelocity); }).find("sensor DOF 2:+X"),
            std::string::npos);
  modal::ModalModel no_mass = m;
  no_mass.modes[1].modal_mass.reset();
  EXPECT_NE(msg([&] { modal_state_space(no_mass, {1, 3}, {2, 3}, OutputQuantity::kVelocity); }).find("mode 2 (25 Hz): no modal mass"),
            std::string::npos);
  modal::ModalModel complex_shape = m;
  complex_shape.modes[0].shape(1) = Cd(0.8, 0.3);
  EXPECT_NE(msg([&] { modal_state_space(complex_shape, {1, 3}, {2, 3}, OutputQuantity::kVelocity); }).find("mode 1 (10 Hz): the shape is complex"),
            std::string::npos);
  modal::ModalModel undamped = m;
  undamped.modes[2].damping_ratio = 0;
  EXPECT_NE(msg([&] { modal_state_space(undamped, {1, 3}, {2, 3}, OutputQuantity::kVelocity); }).find("mode 3 (47 Hz): damping ratio 0"),
            std::string::npos);
  EXPECT_NE(msg([&] { modal_state_space({}, {1, 3}, {2, 3}, OutputQuantity::kVelocity); }).find("no modes"), std::string::npos);
  EXPECT_NE(msg([] { parse_dof("12", "--sensor"); }).find("--sensor '12' is not NODE:DIR"), std::string::npos);
  EXPECT_NE(msg([] { parse_dof("12:W", "--sensor"); }).find("bad direction"), std::string::npos);
  EXPECT_EQ(parse_dof("12:-rz", "--a"), (modal::Dof{12, -6}));
  EXPECT_EQ(parse_dof("4:2", "--a"), (modal::Dof{4, 2}));
  EXPECT_NE(msg([] { output_quantity_from_string("jerk"); }).find("'jerk'"), std::string::npos);

  io::UffFile none;
  EXPECT_NE(msg([&] { frf_set_from_uff(none, "x.uff"); }).find("x.uff: no FRF"), std::string::npos);
  // Two outputs, one input, but only one FRF per output for a second input: incomplete.
  io::UffFile partial;
  io::UffFunction fn;
  fn.function_type = 4;
  fn.ordinate_precision = 6;
  fn.ordinate.spec_data_type = 12;
  fn.dx = 1;
  fn.re = {1, 2, 3, 4};
  fn.im = {0, 0, 0, 0};
  fn.response_node = 1;
  fn.reference_node = 10;
  partial.functions.push_back(fn);
  fn.response_node = 2;
  fn.reference_node = 11;
  partial.functions.push_back(fn);
  EXPECT_NE(msg([&] { frf_set_from_uff(partial, "p.uff"); }).find("p.uff: the FRF matrix is incomplete"), std::string::npos);
  partial.functions[1].ordinate.spec_data_type = 13;
  EXPECT_NE(msg([&] { frf_set_from_uff(partial, "p.uff"); }).find("ordinate type 13"), std::string::npos);

  const control::StateSpace sys = modal_state_space(m, {1, 3}, {3, 3}, OutputQuantity::kVelocity);
  const signal::FrfSet frf = frfs_through_uff(sys, 0.05, 60, 11);
  ResonanceSearchOptions o;
  o.frequencies_hz = {75};
  EXPECT_NE(msg([&] { resonances_from_frfs(frf, o); }).find("75 Hz is outside"), std::string::npos);
  o.frequencies_hz = {};
  o.band_hz = {30, 20};
  EXPECT_NE(msg([&] { resonances_from_frfs(frf, o); }).find("band 30:20"), std::string::npos);
}

}  // namespace
}  // namespace modalab::core::reduction
