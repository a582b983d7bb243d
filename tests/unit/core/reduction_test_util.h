// Models and checks shared by the core/reduction tests, one test file per source file:
// reduction_lyapunov_test.cc (lyapunov.h), reduction_balanced_test.cc (balanced.h),
// reduction_modal_test.cc (modal.h), reduction_reduce_test.cc (reduce.h).
#pragma once

#include <algorithm>
#include <cmath>
#include <complex>
#include <random>
#include <vector>

#include "core/reduction/balanced.h"
#include "core/reduction/lyapunov.h"
#include "core/reduction/modal.h"

namespace modalab::test::reduction {

using namespace modalab::core::reduction;
using modalab::core::control::StateSpace;
namespace linalg = modalab::core::linalg;

inline Matrix randn(int r, int c, std::mt19937& rng) {
  std::normal_distribution<double> g;
  Matrix M(r, c);
  for (int j = 0; j < c; ++j)
    for (int i = 0; i < r; ++i) M(i, j) = g(rng);
  return M;
}

inline Matrix random_orthogonal(int n, std::mt19937& rng) {
  Eigen::HouseholderQR<Matrix> qr(randn(n, n, rng));
  return qr.householderQ() * Matrix::Identity(n, n);
}

// Random stable A: spectrum of G/√n in the unit disc, shifted left.
inline Matrix random_stable(int n, std::mt19937& rng) {
  return randn(n, n, rng) / std::sqrt(double(n)) - 1.5 * Matrix::Identity(n, n);
}

// Lightly damped modal model: modes ω_i = w0·i^1.2 (rad/s), blocks [0 1; −ω² −2ζω] (or
// the scaled form [−ζω ω_d; −ω_d −ζω] when `scaled`), x = [q; q̇], random B, C.
inline StateSpace modal_model(int modes, double zeta, int m, int p, std::mt19937& rng,
                              bool scaled = true, double w0 = 1.0) {
  const int n = 2 * modes;
  StateSpace s;
  s.A = Matrix::Zero(n, n);
  for (int i = 0; i < modes; ++i) {
    const double w = w0 * std::pow(i + 1.0, 1.2);
    if (scaled) {
      const double wd = w * std::sqrt(1 - zeta * zeta);
      s.A.block(2 * i, 2 * i, 2, 2) << -zeta * w, wd, -wd, -zeta * w;
    } else {
      s.A.block(2 * i, 2 * i, 2, 2) << 0, 1, -w * w, -2 * zeta * w;
    }
  }
  s.B = randn(n, m, rng);
  s.C = randn(p, n, rng);
  s.D = Matrix::Zero(p, m);
  return s;
}

// `flexible` (its A only) with `rigid_modes` rigid-body modes [0 1; 0 0] (a translation or
// rotation: a double eigenvalue at 0) appended, and new random B (m inputs), C (p outputs).
inline StateSpace with_rigid_body_modes(const StateSpace& flexible, int rigid_modes, int m, int p,
                                        std::mt19937& rng) {
  const Eigen::Index nf = flexible.n(), n = nf + 2 * rigid_modes;
  StateSpace s;
  s.A = Matrix::Zero(n, n);
  s.A.topLeftCorner(nf, nf) = flexible.A;
  for (int k = 0; k < rigid_modes; ++k) s.A(nf + 2 * k, nf + 2 * k + 1) = 1;
  s.B = randn(n, m, rng);
  s.C = randn(p, n, rng);
  s.D = Matrix::Zero(p, m);
  return s;
}

inline StateSpace similarity(const StateSpace& s, const Matrix& T) {
  const Eigen::PartialPivLU<Matrix> lu(T);
  StateSpace r = s;
  r.A = lu.solve(s.A * T);
  r.B = lu.solve(s.B);
  r.C = s.C * T;
  return r;
}

inline double lyap_rel_residual(const Matrix& A, const Matrix& X, const Matrix& Q) {
  return (A * X + X * A.transpose() + Q).norm() / (2 * A.norm() * X.norm() + Q.norm());
}

// How far Σ₁ = diag(σ₁..σ_r) is from being both Gramians of a balanced truncation's result
// (the larger of the two normalised Lyapunov residuals).
inline double balanced_residual(const BalancedTruncationResult& res) {
  const StateSpace& m = res.reduced;
  const Matrix S = res.hsv.head(m.n()).asDiagonal();
  return std::max(lyap_rel_residual(m.A, S, m.B * m.B.transpose()),
                  lyap_rel_residual(m.A.transpose(), S, m.C.transpose() * m.C));
}

// One mode q̈ + 2ζωq̇ + ω²q = b u, y = c q̇ (velocity) or c q (displacement).
inline StateSpace single_mode(double w, double zeta, double b, double c, bool velocity = true) {
  StateSpace s;
  s.A.resize(2, 2);
  s.A << 0, 1, -w * w, -2 * zeta * w;
  s.B.resize(2, 1);
  s.B << 0, b;
  s.C.resize(1, 2);
  if (velocity)
    s.C << 0, c;
  else
    s.C << c, 0;
  s.D = Matrix::Zero(1, 1);
  return s;
}

// G(jω) = C (jωI − A)⁻¹ B + D by a dense complex LU solve (ω in rad/s): the reference the
// tests hold the Schur-form and modal-form responses to.
inline Eigen::MatrixXcd dense_response(const StateSpace& s, double w) {
  using cd = std::complex<double>;
  const Eigen::Index n = s.n();
  return s.C.cast<cd>() * (cd(0, w) * Eigen::MatrixXcd::Identity(n, n) - s.A.cast<cd>())
                              .partialPivLu()
                              .solve(s.B.cast<cd>()) +
         s.D.cast<cd>();
}

// Modes ω_k = k rad/s (k = 1..modes) in [q; q̇] blocks, ζ = 0.005: bench_reduction's model.
inline StateSpace bench_modal(int modes, std::mt19937& rng) {
  const int n = 2 * modes;
  StateSpace s;
  s.A = Matrix::Zero(n, n);
  for (int k = 0; k < modes; ++k) {
    const double w = k + 1.0;
    s.A.block(2 * k, 2 * k, 2, 2) << 0, 1, -w * w, -2 * 0.005 * w;
  }
  s.B = randn(n, 2, rng);
  s.C = randn(2, n, rng);
  s.D = Matrix::Zero(2, 2);
  return s;
}

// The note's example: a flexible structure with 42 states (21 modes), one input, one output,
// actuator and sensor placed so that every Hankel singular value is 1. Here a pinned beam
// (bending frequencies ω_k = k² rad/s, k = 1..21, ζ = 0.005) in modal coordinates with
// b_k = 1 and velocity gains c_k = 4ζω_k, so that each mode alone has |b||c|/(4ζω) = 1.
// Exact HSVs of the coupled 42-state model vs the test-data γ_k = 0.5·|H(jω_k)|, both sorted
// against the state number nr as in the note's Fig. 3 (γ_k counted twice: two states a mode).
inline StateSpace beam_42(double zeta, bool alternate_signs) {
  StateSpace s;
  s.A = Matrix::Zero(42, 42);
  s.B = Matrix::Zero(42, 1);
  s.C = Matrix::Zero(1, 42);
  s.D = Matrix::Zero(1, 1);
  for (int k = 0; k < 21; ++k) {
    const double w = (k + 1.0) * (k + 1.0);
    const StateSpace one = single_mode(w, zeta, 1.0, 4 * zeta * w);
    s.A.block(2 * k, 2 * k, 2, 2) = one.A;
    s.B.middleRows(2 * k, 2) = one.B;
    s.C.middleCols(2 * k, 2) = (alternate_signs && k % 2 ? -1.0 : 1.0) * one.C;
  }
  return s;
}
inline std::vector<double> sorted_test_data_hsv(const StateSpace& s) {
  std::vector<double> t;
  for (const auto& m : test_data_indices(resonances_from_model(s)).modes)
    t.insert(t.end(), {m.hsv, m.hsv});
  std::sort(t.rbegin(), t.rend());
  return t;
}

}  // namespace modalab::test::reduction
