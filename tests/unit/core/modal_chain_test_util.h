// Shared by the core/modal identification tests (correlation, SSI-COV, ERA):
// they test against a 3-DOF chain with non-proportional damping
// whose exact poles are the eigenvalues of its state matrix (LumpedStructure::state_space)
// and exact shapes the acceleration part C·ψ of its eigenvectors. Known answers:
//   - exact correlations / Markov parameters (discrete Lyapunov, no estimation error):
//     poles to ~1e-8, the realization is exact;
//   - simulated random response: statistical error only, tolerances from the variance of
//     modal estimates from a record of length T (see kStatSigmas below);
//   - 5 % sensor noise: the brief's 0.5 % / 10 % / MAC 0.98.
// Invariants: orders from the one SVD equal separate computations; poles invariant to a
// channel scaling and to a state similarity transform. Bad input throws naming the field.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <fstream>
#include <limits>
#include <random>

#include "core/control/state_space.h"
#include "core/modal/correlation.h"
#include "core/modal/era.h"
#include "core/modal/ssi_cov.h"
#include "core/modal/stabilization.h"
#include "core/sim/rig.h"
#include "tests/support/error_message.h"

namespace modal = modalab::core::modal;
namespace sim = modalab::core::sim;
namespace control = modalab::core::control;
using Cd = std::complex<double>;

namespace {

constexpr double kFs = 256;  // Hz: the three modes (≈ 20-60 Hz) well below Nyquist

// M q'' + C q' + K q = f: masses 1, 1.5, 2 kg, springs 60/40/30 kN/m (ground-1, 1-2, 2-3),
// a dashpot chain plus an extra 30 N·s/m dashpot at mass 3: not proportional, so the
// modes are complex (MPC < 1).
inline sim::LumpedStructure chain3() {
  sim::LumpedStructure s;
  const int n = 3;
  s.M = Eigen::MatrixXd::Zero(n, n);
  s.K = s.M;
  s.C = s.M;
  const double m[] = {1, 1.5, 2}, k[] = {6e4, 4e4, 3e4}, c[] = {10, 8, 6};
  for (int i = 0; i < n; ++i) {
    s.M(i, i) = m[i];
    s.K(i, i) += k[i];
    s.C(i, i) += c[i];
    if (i > 0) {
      s.K(i - 1, i - 1) += k[i];
      s.K(i - 1, i) -= k[i];
      s.K(i, i - 1) -= k[i];
      s.C(i - 1, i - 1) += c[i];
      s.C(i - 1, i) -= c[i];
      s.C(i, i - 1) -= c[i];
    }
  }
  s.C(2, 2) += 30;
  s.force_dof = 2;
  s.nodes = {1, 2, 3};
  return s;
}

struct ExactModes {
  std::vector<Cd> poles;                 // rad/s, Im > 0, ascending
  std::vector<Eigen::VectorXcd> shapes;  // accelerations, normalised
};

inline ExactModes exact_modes(const sim::LumpedStructure& s) {
  const control::StateSpace ss = s.state_space();
  Eigen::EigenSolver<Eigen::MatrixXd> eig(ss.A);
  const long n = s.M.rows();
  const Eigen::MatrixXcd acc = ss.A.bottomRows(n).cast<Cd>() * eig.eigenvectors();
  std::vector<std::pair<Cd, Eigen::VectorXcd>> v;
  for (long k = 0; k < eig.eigenvalues().size(); ++k)
    if (eig.eigenvalues()(k).imag() > 0)
      v.push_back({eig.eigenvalues()(k), modal::normalize_shape(acc.col(k))});
  std::sort(v.begin(), v.end(),
            [](auto& a, auto& b) { return std::abs(a.first) < std::abs(b.first); });
  ExactModes e;
  for (auto& [p, sh] : v) {
    e.poles.push_back(p);
    e.shapes.push_back(sh);
  }
  return e;
}

// The chain driven by independent unit-variance white forces at every mass (held per
// sample), outputs the accelerations: continuous model and its exact ZOH discretisation.
inline control::StateSpace random_excitation_model(const sim::LumpedStructure& s) {
  control::StateSpace ss = s.state_space();
  const long n = s.M.rows();
  const Eigen::MatrixXd minv = s.M.inverse();
  ss.B = Eigen::MatrixXd::Zero(2 * n, n);
  ss.B.bottomRows(n) = minv;
  ss.C = ss.A.bottomRows(n);
  ss.D = minv;
  return control::discretize_zoh(ss, 1 / kFs);
}

// Exact output correlations of the discrete model with white unit input:
// Σ = A Σ Aᵀ + B Bᵀ, R_0 = CΣCᵀ + DDᵀ, R_k = C A^{k-1} (A Σ Cᵀ + B Dᵀ) for k ≥ 1.
inline modal::OutputCorrelations exact_correlations(const control::StateSpace& d, int max_lag) {
  Eigen::MatrixXd sigma = d.B * d.B.transpose(), ak = d.A;
  for (int it = 0; it < 80; ++it) {  // doubling: Σ = Σ_k A^k B Bᵀ A^kᵀ
    sigma += ak * sigma * ak.transpose();
    ak = ak * ak;
  }
  modal::OutputCorrelations r;
  const Eigen::MatrixXd g = d.A * sigma * d.C.transpose() + d.B * d.D.transpose();
  r.lags.push_back(d.C * sigma * d.C.transpose() + d.D * d.D.transpose());
  Eigen::MatrixXd cak = d.C;
  for (int k = 1; k <= max_lag; ++k) {
    r.lags.push_back(cak * g);
    cak = cak * d.A;
  }
  for (long c = 0; c < d.C.rows(); ++c) r.reference_channels.push_back(int(c));
  return r;
}

// samples × channels response to white input (unit variance), plus white sensor noise of
// noise_fraction × each channel's RMS.
inline Eigen::MatrixXd simulate(const control::StateSpace& d, long samples, uint64_t seed,
                                double noise_fraction = 0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(d.n()), u(d.m());
  Eigen::MatrixXd y(samples, d.p());
  for (long t = -2000; t < samples; ++t) {  // 2000 samples of warm-up into steady state
    for (long j = 0; j < d.m(); ++j) u(j) = g(rng);
    if (t >= 0) y.row(t) = (d.C * x + d.D * u).transpose();
    x = d.A * x + d.B * u;
  }
  if (noise_fraction > 0) {
    const Eigen::VectorXd rms = (y.colwise().squaredNorm() / double(samples)).cwiseSqrt();
    for (long c = 0; c < y.cols(); ++c)
      for (long t = 0; t < samples; ++t) y(t, c) += noise_fraction * rms(c) * g(rng);
  }
  return y;
}

// `count` free-decay records (samples × accelerations) of the chain, each released from a
// random initial state, plus white sensor noise of noise_fraction × each channel's RMS over
// the first second (where the decay carries energy).
inline std::vector<Eigen::MatrixXd> free_decay_records(const sim::LumpedStructure& s, int count,
                                                       long samples, uint64_t seed,
                                                       double noise_fraction = 0) {
  const control::StateSpace ss = s.state_space();
  const auto d = control::discretize_zoh(ss, 1 / kFs);
  const long n = s.M.rows();
  const Eigen::MatrixXd C = ss.A.bottomRows(n);
  std::vector<Eigen::MatrixXd> records;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  for (int q = 0; q < count; ++q) {
    Eigen::VectorXd x(2 * n);
    for (long k = 0; k < 2 * n; ++k) x(k) = g(rng) * (k < n ? 1e-3 : 0.1);
    Eigen::MatrixXd rec(samples, n);
    for (long t = 0; t < rec.rows(); ++t) {
      rec.row(t) = (C * x).transpose();
      x = d.A * x;
    }
    if (noise_fraction > 0) {
      const Eigen::VectorXd rms = (rec.topRows(256).colwise().squaredNorm() / 256.0).cwiseSqrt();
      for (long c = 0; c < n; ++c)
        for (long t = 0; t < rec.rows(); ++t) rec(t, c) += noise_fraction * rms(c) * g(rng);
    }
    records.push_back(rec);
  }
  return records;
}

// The pole of `order` nearest to `exact` (by |Δλ|).
inline const modal::PoleEstimate* nearest(const modal::OrderPoles& order, Cd exact) {
  const modal::PoleEstimate* best = nullptr;
  for (const auto& p : order.poles)
    if (!best || std::abs(p.pole - exact) < std::abs(best->pole - exact)) best = &p;
  return best;
}

inline const modal::OrderPoles& order_of(const modal::PoleSweep& sweep, int n) {
  for (const auto& o : sweep)
    if (o.order == n) return o;
  throw std::logic_error("order not in sweep");
}

inline double rel(double a, double b) { return std::abs(a - b) / std::abs(b); }

// Statistical error of modal estimates from a random-response record of length T (s):
// for a mode of natural frequency ω and damping ζ the Cramér-Rao-type lower bounds on the
// standard deviations are about
//   σ_f/f ≈ √(ζ / (ω T)),  σ_ζ/ζ ≈ √(1 / (ζ ω T))
// (second-order AR fit to a white-noise-driven mode, Gersch 1974; the same order as
// Bendat & Piersol's half-power-bandwidth errors). SSI-COV is not an efficient estimator:
// its standard deviations are 2-3 times these bounds (Reynders, Pintelon & De Roeck 2008,
// "Uncertainty bounds on modal parameters obtained from stochastic subspace
// identification", MSSP 22). Tests allow 8 bounds ≈ 3 of SSI's own standard deviations;
// the errors seen with the fixed seeds are up to 6 bounds.
constexpr double kStatSigmas = 8;
inline double freq_tolerance(Cd pole, double T) {
  const double w = std::abs(pole), z = modal::damping_ratio(pole);
  return kStatSigmas * std::sqrt(z / (w * T));
}
inline double damping_tolerance(Cd pole, double T) {
  const double w = std::abs(pole), z = modal::damping_ratio(pole);
  return kStatSigmas * std::sqrt(1 / (z * w * T));
}

}  // namespace
