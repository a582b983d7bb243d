// core::reduction::reduce, the one driver of modalab-reduced and `modalab reduce`: each
// kind of input against what defines its answer, written here (balanced truncation's
// bounds, a two-mode structure's transfer function, the resonances of its FRFs), and the
// refusals that name the input.
#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <numbers>

#include "core/modal/frf_synthesis.h"
#include "core/reduction/reduce.h"
#include "reduction_test_util.h"
#include "tests/support/error_message.h"

namespace modalab::test::reduction {
namespace {

namespace red = core::reduction;
using core::modal::Dof;
using cd = std::complex<double>;
constexpr double kPi = std::numbers::pi;

red::ReductionInput state_space_input(const StateSpace& s) {
  red::ReductionInput in;
  in.kind = red::ReductionInput::Kind::kStateSpace;
  in.system = s;
  in.name = "the test model";
  return in;
}

red::ReductionInput modes_input(const core::modal::ModalModel& model) {
  red::ReductionInput in;
  in.kind = red::ReductionInput::Kind::kModes;
  in.modes = model;
  in.name = "two-modes.uff";
  return in;
}

// σ_max(G(jω)) of a state-space model, by its definition C (jωI − A)⁻¹ B + D.
double gain(const StateSpace& s, double w) {
  const Eigen::MatrixXcd G =
      s.C.cast<cd>() *
          (cd(0, w) * Eigen::MatrixXcd::Identity(s.n(), s.n()) - s.A.cast<cd>()).inverse() *
          s.B.cast<cd>() +
      s.D.cast<cd>();
  return Eigen::JacobiSVD<Eigen::MatrixXcd>(G).singularValues()(0);
}

// Two real normal modes, mass-normalised (ψᵀMψ = 1, 1/√kg), at DOFs 1:+Z and 2:+Z.
struct TwoModes {
  double f[2] = {3.0, 11.0};  // Hz
  double zeta[2] = {0.02, 0.01};
  double psi[2][2] = {{0.6, 0.8}, {0.8, -0.6}};  // psi[mode][dof]
  core::modal::ModalModel model() const {
    core::modal::ModalModel m;
    m.method = "uff55";
    m.dofs = {{1, 3}, {2, 3}};
    for (int r = 0; r < 2; ++r) {
      core::modal::Mode mode;
      mode.pole = core::modal::pole_from(f[r], zeta[r]);
      mode.frequency_hz = f[r];
      mode.damping_ratio = zeta[r];
      mode.shape = Eigen::VectorXcd(2);
      mode.shape << psi[r][0], psi[r][1];
      mode.mass_normalised = true;
      m.modes.push_back(mode);
    }
    return m;
  }
  // The same, measured with the force at DOF 1 (the FRFs' reference).
  core::modal::ModalModel tested() const {
    core::modal::ModalModel m = model();
    m.references = {{1, 3}};
    return m;
  }
  // Displacement at DOF 2 per force at DOF 1: Σ_r ψ_r(2)ψ_r(1) / (ω_r² − ω² + 2jζ_rω_rω).
  cd receptance(double w) const {
    cd h = 0;
    for (int r = 0; r < 2; ++r) {
      const double wr = 2 * kPi * f[r];
      h += psi[r][1] * psi[r][0] / cd(wr * wr - w * w, 2 * zeta[r] * wr * w);
    }
    return h;
  }
};

TEST(Reduce, BalancedTruncationOfTheNotesExampleStaysWithinItsBounds) {
  const StateSpace beam = beam_42(0.005, false);
  red::ReductionOptions o;
  o.order = 20;
  const red::ReductionReport r = red::reduce(state_space_input(beam), o);
  EXPECT_EQ(r.source, "state-space");
  EXPECT_EQ(r.states, 42);
  ASSERT_EQ(r.hsv.size(), 42);
  // One path with balanced truncation: the HSVs are the very ones hankel_singular_values
  // computes (the same Schur form and factors), not a second computation.
  const Eigen::VectorXd direct = red::hankel_singular_values(beam).hsv;
  for (int i = 0; i < 42; ++i) EXPECT_EQ(r.hsv(i), direct(i)) << i;
  // Balanced truncation's defining bounds: σ_{r+1} ≤ ‖G − G_r‖∞ ≤ 2·Σ_{i>r} σ_i.
  EXPECT_EQ(r.order, 20);
  EXPECT_EQ(r.reduced.n(), 20);
  ASSERT_TRUE(r.error_bound);
  EXPECT_NEAR(*r.error_bound, 2 * r.hsv.tail(22).sum(), 1e-12 * *r.error_bound);
  EXPECT_GE(r.hinf_error, r.hsv(20) * (1 - 1e-6));
  EXPECT_LE(r.hinf_error, *r.error_bound);
  // The error at the frequency reported, from the two models' responses by hand (the grid
  // estimate is attained there, to the grid's resolution of ‖G − G_r‖).
  const double w = r.hinf_frequency;
  const cd g = (beam.C.cast<cd>() *
                (cd(0, w) * Eigen::MatrixXcd::Identity(42, 42) - beam.A.cast<cd>()).inverse() *
                beam.B.cast<cd>())(0, 0);
  const cd gr =
      (r.reduced.C.cast<cd>() *
       (cd(0, w) * Eigen::MatrixXcd::Identity(20, 20) - r.reduced.A.cast<cd>()).inverse() *
       r.reduced.B.cast<cd>())(0, 0) +
      r.reduced.D(0, 0);
  EXPECT_NEAR(std::abs(g - gr), r.hinf_error, 1e-9 * r.hinf_error);
  // The note's indices: one per mode, γ = 0.5·|H(jω_k)| ≈ 1 for the low modes (each mode
  // alone has HSV 1 by construction).
  ASSERT_EQ(r.indices.modes.size(), 21u);
  for (int k = 0; k < 10; ++k) EXPECT_NEAR(r.indices.modes[size_t(k)].hsv, 1.0, 0.01) << k;
  // The JSON carries the same numbers.
  const auto j = red::reduction_report_json(r);
  EXPECT_EQ(j["order"], 20);
  EXPECT_EQ(j["hankel_singular_values"].size(), 42u);
  EXPECT_EQ(j["model"]["A"].size(), 20u);
  EXPECT_TRUE(j["error_bound"].is_number());
}

TEST(Reduce, ModalTruncationHasNoBoundButKeepsTheLargestModes) {
  const StateSpace beam = beam_42(0.005, true);
  red::ReductionOptions o;
  o.order = 10;
  o.method = red::ReductionMethod::kModal;
  const red::ReductionReport r = red::reduce(state_space_input(beam), o);
  EXPECT_EQ(r.order, 10);
  EXPECT_FALSE(r.error_bound);
  EXPECT_TRUE(red::reduction_report_json(r)["error_bound"].is_null());
  // The error is at least the largest dropped mode's peak (|G − G_r| at its resonance is
  // dominated by it): every mode alone has HSV 1 (peak gain 2), so > 1.
  EXPECT_GT(r.hinf_error, 1.0);
}

TEST(Reduce, ModesBecomeTheirModalModelWhoseResponseIsTheStructuresOwn) {
  const TwoModes t;
  red::ReductionInput in = modes_input(t.model());
  red::ReductionOptions o;
  o.order = 4;  // every state: the reduced model is the full one, balanced
  o.actuator = "1:+Z";
  o.sensor = "2:+Z";
  const red::ReductionReport r = red::reduce(in, o);
  EXPECT_EQ(r.source, "uff55");
  EXPECT_EQ(r.mode_count, 2u);
  EXPECT_EQ(r.states, 4);
  for (double w : {2 * kPi * 1.0, 2 * kPi * 3.0, 2 * kPi * 7.5, 2 * kPi * 11.0, 2 * kPi * 40.0})
    EXPECT_NEAR(gain(r.reduced, w), std::abs(t.receptance(w)), 1e-9 * std::abs(t.receptance(w)))
        << w;
  // The indices' resonances are the modes' own ω and ζ.
  ASSERT_EQ(r.indices.modes.size(), 2u);
  for (int k = 0; k < 2; ++k) {
    EXPECT_NEAR(r.indices.modes[size_t(k)].resonance.omega, 2 * kPi * t.f[k], 1e-9 * t.f[k]) << k;
    EXPECT_NEAR(r.indices.modes[size_t(k)].resonance.zeta, t.zeta[k], 1e-9) << k;
  }
  const auto j = red::reduction_report_json(r);
  EXPECT_EQ(j["actuator"], "1:+Z");
  EXPECT_EQ(j["sensor"], "2:+Z");
  EXPECT_EQ(j["output_quantity"], "displacement");
  // A stored fit's modes say so.
  in.fit_result = "fit-7";
  const auto jf = red::reduction_report_json(red::reduce(in, o));
  EXPECT_EQ(jf["source"], "fit");
  EXPECT_EQ(jf["fit_result"], "fit-7");
}

TEST(Reduce, FrfsGiveTheIndicesOfTheirResonancesAndWholeModes) {
  const TwoModes t;
  Eigen::VectorXd grid = Eigen::VectorXd::LinSpaced(4001, 0.5, 20.5);  // 5 mHz lines
  red::ReductionInput in;
  in.kind = red::ReductionInput::Kind::kFrfs;
  in.frfs = core::modal::synthesize_frfs(t.tested(), grid, core::signal::FrfType::kReceptance);
  in.name = "two-modes-58.uff";
  red::ReductionOptions o;
  o.order = 2;  // one whole mode
  const red::ReductionReport r = red::reduce(in, o);
  EXPECT_EQ(r.source, "uff58");
  EXPECT_FALSE(r.exact_model);
  ASSERT_EQ(r.frf_resonances.size(), 2u);
  for (int k = 0; k < 2; ++k) {
    // The peak of a lightly damped mode lies at ω_r·√(1 − 2ζ²), within a line (5 mHz).
    EXPECT_NEAR(r.frf_resonances[size_t(k)].frequency_hz, t.f[k], 0.006) << k;
    // ζ from the half-power band, to the band's resolution (2 lines of 2ζf).
    EXPECT_NEAR(r.frf_resonances[size_t(k)].resonance.zeta, t.zeta[k], 0.1 * t.zeta[k]) << k;
  }
  EXPECT_EQ(r.order, 2);
  ASSERT_EQ(r.kept_modes.size(), 1u);
  // Kept: the mode with the largest γ = 0.5·‖H(jω_r)‖; dropped: the other's, counted for
  // both its states, twice (the a-priori bound's 2·Σ).
  const int kept = r.kept_modes[0] - 1, dropped = 1 - kept;
  EXPECT_GT(r.indices.modes[size_t(kept)].hsv, r.indices.modes[size_t(dropped)].hsv);
  ASSERT_TRUE(r.error_bound);
  EXPECT_NEAR(*r.error_bound, 4 * r.indices.modes[size_t(dropped)].hsv, 1e-15);
  const auto j = red::reduction_report_json(r);
  EXPECT_TRUE(j["hankel_singular_values"].is_null());
  EXPECT_TRUE(j["model"].is_null());
  EXPECT_EQ(j["kept_modes"].size(), 1u);
}

TEST(Reduce, RefusalsNameTheInputAndTheOption) {
  const TwoModes t;
  const red::ReductionInput modes = modes_input(t.model());
  red::ReductionOptions o;
  o.order = 2;
  auto message = [](const red::ReductionInput& in, const red::ReductionOptions& opt) {
    return modalab::test::error_message([&] { red::reduce(in, opt); });
  };
  EXPECT_NE(message(modes, o).find("two-modes.uff: modes need --actuator"), std::string::npos)
      << message(modes, o);
  o.actuator = "1:+Z";
  o.sensor = "9:+Z";  // not among the modes' DOFs
  EXPECT_NE(message(modes, o).find("two-modes.uff"), std::string::npos) << message(modes, o);
  red::ReductionInput frfs;
  frfs.kind = red::ReductionInput::Kind::kFrfs;
  frfs.frfs = core::modal::synthesize_frfs(t.tested(), Eigen::VectorXd::LinSpaced(401, 0.5, 20.5),
                                           core::signal::FrfType::kReceptance);
  frfs.name = "two-modes-58.uff";
  EXPECT_NE(message(frfs, o).find("two-modes-58.uff: --actuator/--sensor apply to UFF 55 modes"),
            std::string::npos);
  red::ReductionOptions none;  // neither order nor tolerance
  EXPECT_NE(message(state_space_input(beam_42(0.005, false)), none)
                .find("give --order R or --tolerance E"),
            std::string::npos);
  StateSpace discrete = beam_42(0.005, false);
  discrete.dt = 0.01;
  EXPECT_NE(message(state_space_input(discrete), o)
                .find("the test model: reduce: the model is discrete (dt = 0.01 s)"),
            std::string::npos)
      << message(state_space_input(discrete), o);
  red::ReductionOptions too_many;
  too_many.order = 50;
  EXPECT_NE(message(state_space_input(beam_42(0.005, false)), too_many)
                .find("exceeds the model's 42 states"),
            std::string::npos)
      << message(state_space_input(beam_42(0.005, false)), too_many);
  EXPECT_THROW(red::reduction_method_from_string("svd"), std::invalid_argument);
  EXPECT_THROW(red::read_reduction_input("/nonexistent/model.json"), std::invalid_argument);
}

}  // namespace
}  // namespace modalab::test::reduction
