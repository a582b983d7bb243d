// pLSCF, LSFD and FRF synthesis against the exact FRFs of lumped structures
// (H(ω) = (K - ω²M + jωC)⁻¹, accelerance -ω²H) whose poles and complex modes are the
// eigenvalues and eigenvectors of the state matrix of sim::LumpedStructure; plus the
// invariants (synthesis reproduces the FRFs, poles do not depend on the FRF units,
// ψᵀMψ = 1 from the driving-point scaling) and bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <random>

#include "core/modal/frf_synthesis.h"
#include "core/modal/lsfd.h"
#include "core/modal/plscf.h"
#include "core/sim/rig.h"

namespace modal = modalab::core::modal;
namespace sig = modalab::core::signal;
namespace sim = modalab::core::sim;
using cd = std::complex<double>;

namespace {

// A 4-mass chain, ground spring at mass 1, modes ~9-50 Hz.
sim::LumpedStructure chain(bool proportional) {
  sim::LumpedStructure s;
  const Eigen::Vector4d mass(1.0, 1.5, 0.8, 1.2);
  const double k[4] = {2.0e4, 1.5e4, 1.2e4, 1.0e4};  // ground-1, 1-2, 2-3, 3-4
  s.M = mass.asDiagonal();
  s.K = Eigen::MatrixXd::Zero(4, 4);
  s.K(0, 0) += k[0];
  for (int i = 1; i < 4; ++i) {
    s.K(i - 1, i - 1) += k[i];
    s.K(i, i) += k[i];
    s.K(i - 1, i) -= k[i];
    s.K(i, i - 1) -= k[i];
  }
  if (proportional) {
    s.C = 0.5 * s.M + 2e-4 * s.K;  // Rayleigh: ζ ≈ 1-3 % over the modes
  } else {
    // dampers at the ground and between masses 2 and 3 only: complex modes
    s.C = Eigen::MatrixXd::Zero(4, 4);
    s.C(0, 0) += 6.0;
    s.C(1, 1) += 12.0;
    s.C(2, 2) += 12.0;
    s.C(1, 2) -= 12.0;
    s.C(2, 1) -= 12.0;
  }
  s.nodes = {1, 2, 3, 4};
  return s;
}

struct Exact {
  std::vector<cd> poles;    // Im > 0, ascending frequency
  Eigen::MatrixXcd shapes;  // displacement part of the state eigenvectors, one column per pole
};

Exact exact_modes(const sim::LumpedStructure& s) {
  const Eigen::MatrixXd a = s.state_space().A;
  Eigen::EigenSolver<Eigen::MatrixXd> es(a);
  const Eigen::Index n = s.M.rows();
  std::vector<std::pair<cd, Eigen::VectorXcd>> modes;
  for (Eigen::Index i = 0; i < a.rows(); ++i)
    if (es.eigenvalues()(i).imag() > 0)
      modes.emplace_back(es.eigenvalues()(i), es.eigenvectors().col(i).head(n));
  std::sort(modes.begin(), modes.end(),
            [](const auto& x, const auto& y) { return std::abs(x.first) < std::abs(y.first); });
  Exact e;
  e.shapes.resize(n, Eigen::Index(modes.size()));
  for (size_t i = 0; i < modes.size(); ++i) {
    e.poles.push_back(modes[i].first);
    e.shapes.col(Eigen::Index(i)) = modes[i].second;
  }
  return e;
}

// Exact FRFs at every DOF for forces at `inputs`, on 0..f_max Hz.
sig::FrfSet exact_frfs(const sim::LumpedStructure& s, const std::vector<int>& inputs,
                       sig::FrfType type, double f_max = 80, double df = 0.05) {
  const int n = int(s.M.rows()), lines = int(std::lround(f_max / df)) + 1;
  sig::FrfSet frf;
  frf.frequency_hz = Eigen::VectorXd::LinSpaced(lines, 0, f_max);
  for (int i = 0; i < n; ++i) frf.outputs.push_back({s.nodes[i], 3});
  for (int i : inputs) frf.inputs.push_back({s.nodes[i], 3});
  frf.type = type;
  frf.data.resize(lines, n * Eigen::Index(inputs.size()));
  for (int k = 0; k < lines; ++k) {
    const double w = 2 * std::numbers::pi * frf.frequency_hz(k);
    const Eigen::MatrixXcd dyn =
        s.K.cast<cd>() - w * w * s.M.cast<cd>() + cd(0, w) * s.C.cast<cd>();
    const Eigen::MatrixXcd h = dyn.partialPivLu().inverse();
    const cd fac = type == sig::FrfType::kReceptance ? cd(1, 0)
                   : type == sig::FrfType::kMobility ? cd(0, w)
                                                     : cd(-w * w, 0);
    for (size_t i = 0; i < inputs.size(); ++i)
      for (int o = 0; o < n; ++o)
        frf.data(k, frf.column(o, Eigen::Index(i))) = fac * h(o, inputs[i]);
  }
  return frf;
}

// Multiplicative complex Gaussian noise: H·(1 + level·ε), E|ε|² = 1.
sig::FrfSet with_noise(sig::FrfSet frf, double level, unsigned seed) {
  std::mt19937 gen(seed);
  std::normal_distribution<double> g(0, std::sqrt(0.5));
  for (Eigen::Index c = 0; c < frf.data.cols(); ++c)
    for (Eigen::Index k = 0; k < frf.lines(); ++k)
      frf.data(k, c) *= 1.0 + level * cd(g(gen), g(gen));
  return frf;
}

modal::PlscfOptions options(int max_order) {
  modal::PlscfOptions o;
  o.band_hz[0] = 2;
  o.band_hz[1] = 70;
  o.min_order = 2;
  o.max_order = max_order;
  return o;
}

std::vector<double> frequencies_hz(const Exact& e) {
  std::vector<double> f;
  for (cd p : e.poles) f.push_back(modal::natural_frequency_hz(p));
  return f;
}

double rel(double a, double b) { return std::abs(a - b) / std::abs(b); }

// The worst relative frequency and damping errors and the worst MAC of the poles picked at
// `order` against the exact modes.
struct PoleErrors {
  double frequency = 0, damping = 0;
};
PoleErrors pole_errors(const std::vector<modal::PoleEstimate>& picked, const Exact& e) {
  PoleErrors err;
  for (size_t i = 0; i < e.poles.size(); ++i) {
    err.frequency = std::max(err.frequency, rel(modal::natural_frequency_hz(picked[i].pole),
                                                modal::natural_frequency_hz(e.poles[i])));
    err.damping = std::max(
        err.damping, rel(modal::damping_ratio(picked[i].pole), modal::damping_ratio(e.poles[i])));
  }
  return err;
}

}  // namespace

// Noise-free accelerance, two references, non-proportional damping. Tolerances: the z-basis
// model is not exactly rational in jω, so the poles carry a small model error that the
// over-modelled numerator (order 40) keeps far below 0.01 % / 0.5 %.
TEST(Plscf, NoiseFreeRecoversPolesAndComplexShapes) {
  const auto s = chain(false);
  const Exact e = exact_modes(s);
  const auto frf = exact_frfs(s, {0, 3}, sig::FrfType::kAccelerance);
  const auto result = modal::plscf(frf, options(40));
  EXPECT_EQ(result.references, 2);
  EXPECT_EQ(result.numerator_order, 40);
  EXPECT_EQ(int(result.sweep.size()), 39);
  EXPECT_EQ(result.companion_orders, 39);  // m = 2: every order by the companion matrix
  const int order = 20;
  const auto picked = modal::poles_nearest(result.sweep, order, frequencies_hz(e));
  const PoleErrors err = pole_errors(picked, e);
  EXPECT_LT(err.frequency, 1e-4);
  EXPECT_LT(err.damping, 5e-3);
  for (const auto& p : picked) ASSERT_EQ(p.participation.size(), 2);

  // non-proportional damping: modes 2-4 are complex (exact MPC 0.99, 0.93, 0.90)
  EXPECT_LT(modal::mpc(e.shapes.col(3)), 0.95);
  const auto fit = modal::lsfd(frf, picked, {});
  EXPECT_TRUE(fit.polyreference);
  EXPECT_EQ(fit.driving_points, 2);
  ASSERT_EQ(fit.model.modes.size(), e.poles.size());
  for (size_t i = 0; i < e.poles.size(); ++i) {
    EXPECT_GT(modal::mac(fit.model.modes[i].shape, e.shapes.col(Eigen::Index(i))), 0.999)
        << "mode " << i;
    EXPECT_NEAR(fit.model.modes[i].mpc, modal::mpc(e.shapes.col(Eigen::Index(i))), 1e-3)
        << "mode " << i;
  }
  // Invariant: the model synthesised from the fit reproduces the FRFs it was fitted to.
  // The pole error above (~1e-6 relative, ~1e-4 of a half-power bandwidth) bounds how
  // closely; the exact-pole test below checks the 1e-6 level.
  const auto synth = modal::synthesize_frfs(fit.model, frf.frequency_hz, frf.type);
  const auto q = modal::compare_frfs(frf, synth, {2, 70});
  EXPECT_LT(q.total_error_percent, 0.1);
  EXPECT_GT(q.min_frac, 0.9999);
}

// The same structure with 5 % multiplicative complex noise on every line.
TEST(Plscf, FivePercentNoiseStaysWithinTolerances) {
  const auto s = chain(false);
  const Exact e = exact_modes(s);
  const auto frf = with_noise(exact_frfs(s, {0, 3}, sig::FrfType::kAccelerance), 0.05, 7);
  const auto result = modal::plscf(frf, options(40));
  const auto picked = modal::poles_nearest(result.sweep, 20, frequencies_hz(e));
  const PoleErrors err = pole_errors(picked, e);
  EXPECT_LT(err.frequency, 5e-3);
  EXPECT_LT(err.damping, 0.10);
  const auto fit = modal::lsfd(frf, picked, {});
  for (size_t i = 0; i < e.poles.size(); ++i)
    EXPECT_GT(modal::mac(fit.model.modes[i].shape, e.shapes.col(Eigen::Index(i))), 0.98)
        << "mode " << i;
  EXPECT_TRUE(result.minimum_norm_orders.empty());
}

// One reference: the Aberth root finder (no companion matrix) and participation [1].
TEST(Plscf, SingleReferenceUsesPolynomialRoots) {
  const auto s = chain(false);
  const Exact e = exact_modes(s);
  const auto frf = with_noise(exact_frfs(s, {3}, sig::FrfType::kAccelerance), 0.01, 3);
  const auto result = modal::plscf(frf, options(40));
  EXPECT_EQ(result.companion_orders, 0);
  const auto picked = modal::poles_nearest(result.sweep, 30, frequencies_hz(e));
  const PoleErrors err = pole_errors(picked, e);
  EXPECT_LT(err.frequency, 2e-3);
  EXPECT_LT(err.damping, 0.05);
  EXPECT_EQ(picked[0].participation.size(), 1);
}

// Invariant: the FRF units do not change the poles (M scales by c², α not at all), and a
// constant weight is a unit change too; per-output weights of 1 equal no weights.
TEST(Plscf, PolesDoNotDependOnFrfUnitsOrConstantWeights) {
  const auto s = chain(false);
  auto frf = with_noise(exact_frfs(s, {0, 3}, sig::FrfType::kAccelerance), 0.05, 11);
  const auto base = modal::plscf(frf, options(24));
  auto scaled = frf;
  scaled.data *= 1.0 / 9.80665e3;  // m/s²/N -> g/kN... any unit
  const auto in_g = modal::plscf(scaled, options(24));
  auto weighted_opts = options(24);
  weighted_opts.line_weights = Eigen::MatrixXd::Ones(frf.lines(), 4);
  const auto weighted = modal::plscf(frf, weighted_opts);
  ASSERT_EQ(base.sweep.size(), in_g.sweep.size());
  for (size_t q = 0; q < base.sweep.size(); ++q) {
    for (const auto* other : {&in_g, &weighted}) {
      ASSERT_EQ(base.sweep[q].poles.size(), other->sweep[q].poles.size())
          << "order " << base.sweep[q].order;
      for (size_t i = 0; i < base.sweep[q].poles.size(); ++i) {
        // physical poles to ~1e-10; spurious ones are worse conditioned: 1e-6
        EXPECT_LT(std::abs(base.sweep[q].poles[i].pole - other->sweep[q].poles[i].pole),
                  1e-6 * std::abs(base.sweep[q].poles[i].pole));
      }
    }
  }
}

// Invariant: with the exact poles, LSFD + synthesis reproduce noise-free FRFs to rounding
// (the model class contains the data), for every FRF type and mode model that applies.
TEST(Lsfd, ExactPolesReproduceTheFrfs) {
  const auto s = chain(false);
  const Exact e = exact_modes(s);
  std::vector<modal::PoleEstimate> poles;
  for (cd p : e.poles) poles.push_back({p, {}, {}});
  for (auto type :
       {sig::FrfType::kReceptance, sig::FrfType::kMobility, sig::FrfType::kAccelerance}) {
    const auto frf = exact_frfs(s, {0, 3}, type);
    modal::LsfdOptions o;
    o.band_hz[0] = 2;
    o.band_hz[1] = 70;
    const auto fit = modal::lsfd(frf, poles, o);
    EXPECT_FALSE(fit.polyreference);  // no participation given
    const auto synth = modal::synthesize_frfs(fit.model, frf.frequency_hz, type);
    const auto q = modal::compare_frfs(frf, synth, {2, 70});
    EXPECT_LT(q.total_error_percent / 100, 1e-6) << "type " << int(type);
    // All modes are in the band: the residuals are ~0 relative to the FRF level.
    for (size_t i = 0; i < e.poles.size(); ++i)
      EXPECT_GT(modal::mac(fit.model.modes[i].shape, e.shapes.col(Eigen::Index(i))), 0.999999);
  }
}

// Driving-point scaling: for proportional damping the LSFD shapes are the mass-normalised
// modes, ψᵀMψ = 1 (1 %: the poles come from pLSCF, noise-free), with both mode models.
TEST(Lsfd, DrivingPointScalingGivesUnitModalMass) {
  const auto s = chain(true);
  const auto frf = exact_frfs(s, {0, 3}, sig::FrfType::kAccelerance);
  const Exact e = exact_modes(s);
  const auto sweep = modal::plscf(frf, options(40)).sweep;
  const auto picked = modal::poles_nearest(sweep, 20, frequencies_hz(e));
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> ges(s.K, s.M);  // φᵀMφ = I
  for (auto model :
       {modal::LsfdOptions::ModeModel::kComplex, modal::LsfdOptions::ModeModel::kRealNormal}) {
    modal::LsfdOptions o;
    o.band_hz[0] = 2;
    o.band_hz[1] = 70;
    o.mode_model = model;
    const auto fit = modal::lsfd(frf, picked, o);
    for (size_t i = 0; i < e.poles.size(); ++i) {
      const auto& mode = fit.model.modes[i];
      EXPECT_TRUE(mode.mass_normalised);
      ASSERT_TRUE(mode.modal_mass.has_value());
      EXPECT_EQ(*mode.modal_mass, 1.0);
      const cd mass = mode.shape.transpose() * s.M.cast<cd>() * mode.shape;
      EXPECT_NEAR(mass.real(), 1.0, 0.01) << "mode " << i;
      EXPECT_NEAR(mass.imag(), 0.0, 0.01) << "mode " << i;
      EXPECT_GT(mode.mpc, 0.9999);
      EXPECT_GT(modal::mac(mode.shape, ges.eigenvectors().col(Eigen::Index(i)).cast<cd>()), 0.9999);
      // same sign convention as the driving point: ψ_p > 0
      const Eigen::VectorXd phi = ges.eigenvectors().col(Eigen::Index(i));
      const double sign = mode.shape.real().dot(phi) > 0 ? 1 : -1;
      EXPECT_LT((mode.shape.real() - sign * phi).norm(), 0.01 * phi.norm());
    }
  }
}

// The lower and upper residuals take up the modes outside the fit band, with the
// documented sign convention (receptance-equivalent -LR/ω² + UR). FRFs synthesised from two
// mass-normalised real modes, fitted in 8-40 Hz with the 20 Hz pole only: a 1 Hz mode
// below gives LR ≈ φ_o φ_p (its mass line), a 200 Hz mode above gives UR ≈ φ_o φ_p/ω²
// (its static flexibility), to the (ω_low/ω)² ≤ 1.6 % and (ω/ω_high)² ≤ 4 % terms that
// the residuals leave out: 8 %.
TEST(Lsfd, ResidualsAbsorbOutOfBandModes) {
  Eigen::MatrixXd phi(3, 2);
  phi << 0.5, 0.8,  //
      0.7, -0.2,    //
      0.4, -0.6;
  for (const double f_out : {1.0, 200.0}) {
    modal::ModalModel truth;
    truth.dofs = {{1, 3}, {2, 3}, {3, 3}};
    truth.references = {{1, 3}};
    for (const double f : {f_out, 20.0}) {
      modal::Mode mode;
      mode.pole = modal::pole_from(f, 0.02);
      mode.shape = phi.col(f == 20.0 ? 1 : 0).cast<cd>();
      mode.mass_normalised = true;  // no participation: L = φ_p/(2jω_d)
      truth.modes.push_back(mode);
    }
    const auto frf = modal::synthesize_frfs(truth, Eigen::VectorXd::LinSpaced(2001, 0, 100),
                                            sig::FrfType::kAccelerance);
    modal::LsfdOptions o;
    o.band_hz[0] = 8;
    o.band_hz[1] = 40;
    const std::vector<modal::PoleEstimate> poles = {{modal::pole_from(20, 0.02), {}, {}}};
    const auto with = modal::lsfd(frf, poles, o);
    o.lower_residual = o.upper_residual = false;
    const auto without = modal::lsfd(frf, poles, o);
    EXPECT_LT(with.error_percent, 0.1 * without.error_percent) << f_out;
    EXPECT_EQ(without.model.lower_residual.size(), 0);
    ASSERT_EQ(with.model.lower_residual.rows(), 3);
    ASSERT_EQ(with.model.upper_residual.cols(), 1);
    const double w_out = 2 * std::numbers::pi * f_out;
    for (int out = 0; out < 3; ++out) {
      const double expected = phi(out, 0) * phi(0, 0);
      if (f_out < 20)
        EXPECT_NEAR(with.model.lower_residual(out, 0).real(), expected, 0.08 * std::abs(expected))
            << out;
      else
        EXPECT_NEAR(with.model.upper_residual(out, 0).real(), expected / (w_out * w_out),
                    0.08 * std::abs(expected) / (w_out * w_out))
            << out;
    }
    // and the 20 Hz mode itself comes back mass-normalised
    EXPECT_GT(modal::mac(with.model.modes[0].shape, phi.col(1).cast<cd>()), 0.9999);
    EXPECT_NEAR(with.model.modes[0].shape(0).real(), phi(0, 1), 0.01 * phi(0, 1));
  }
}

TEST(Plscf, BadInputIsRejectedWithTheNumbers) {
  const auto s = chain(false);
  const auto frf = exact_frfs(s, {0}, sig::FrfType::kAccelerance, 80, 0.5);  // 161 lines
  auto o = options(20);
  o.band_hz[1] = 900;
  try {
    modal::plscf(frf, o);
    FAIL() << "band outside the grid accepted";
  } catch (const std::invalid_argument& ex) {
    EXPECT_NE(std::string(ex.what()).find("2-900 Hz is outside the FRF grid 0-80 Hz"),
              std::string::npos)
        << ex.what();
  }
  o = options(100);  // 137 lines in 2-70 Hz, needs 202
  try {
    modal::plscf(frf, o);
    FAIL() << "order too high accepted";
  } catch (const std::invalid_argument& ex) {
    const std::string w = ex.what();
    EXPECT_NE(w.find("max_order 100 needs at least 202 lines"), std::string::npos) << w;
    EXPECT_NE(w.find("has 137"), std::string::npos) << w;
  }
  auto bad = frf;
  bad.data(40, 2) = cd(std::nan(""), 0);
  try {
    modal::plscf(bad, options(20));
    FAIL() << "NaN accepted";
  } catch (const std::invalid_argument& ex) {
    EXPECT_NE(std::string(ex.what()).find("not finite at line 40 (20 Hz), column 2"),
              std::string::npos)
        << ex.what();
  }
  o = options(20);
  o.min_order = 0;
  EXPECT_THROW(modal::plscf(frf, o), std::invalid_argument);
  o = options(20);
  o.line_weights = Eigen::MatrixXd::Ones(10, 1);
  EXPECT_THROW(modal::plscf(frf, o), std::invalid_argument);
  o.line_weights = -Eigen::MatrixXd::Ones(frf.lines(), 1);
  EXPECT_THROW(modal::plscf(frf, o), std::invalid_argument);
  EXPECT_THROW(modal::poles_nearest(modal::plscf(frf, options(20)).sweep, 99, {10}),
               std::invalid_argument);
}

TEST(Lsfd, BadInputIsRejectedWithTheNumbers) {
  const auto s = chain(false);
  const Exact e = exact_modes(s);
  const auto frf = exact_frfs(s, {0}, sig::FrfType::kAccelerance, 80, 0.5);
  std::vector<modal::PoleEstimate> poles;
  for (cd p : e.poles) poles.push_back({p, {}, {}});
  modal::LsfdOptions o;
  o.band_hz[0] = 20;
  o.band_hz[1] = 25;  // 11 lines for 4·2 + 2 = 10 unknowns
  try {
    modal::lsfd(frf, poles, o);
    FAIL() << "too few lines accepted";
  } catch (const std::invalid_argument& ex) {
    EXPECT_NE(std::string(ex.what()).find("11 lines in the band 20-25 Hz for 10 real unknowns"),
              std::string::npos)
        << ex.what();
    EXPECT_NE(std::string(ex.what()).find("needs at least 20"), std::string::npos) << ex.what();
  }
  EXPECT_THROW(modal::lsfd(frf, {}, {}), std::invalid_argument);
  auto unstable = poles;
  unstable[1].pole = std::conj(unstable[1].pole);
  EXPECT_THROW(modal::lsfd(frf, unstable, {}), std::invalid_argument);
  auto twice = poles;
  twice.push_back(poles[0]);
  EXPECT_THROW(modal::lsfd(frf, twice, {}), std::invalid_argument);
  o.band_hz[0] = 50;
  o.band_hz[1] = 200;
  EXPECT_THROW(modal::lsfd(frf, poles, o), std::invalid_argument);
  // synthesis: a mode without participation that is not mass-normalised
  modal::ModalModel model = modal::lsfd(frf, poles, {}).model;
  model.modes[0].participation.resize(0);
  model.modes[0].mass_normalised = false;
  EXPECT_THROW(modal::synthesize_frfs(model, frf.frequency_hz, frf.type), std::invalid_argument);
}
