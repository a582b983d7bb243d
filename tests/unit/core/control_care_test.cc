// CARE / LQR (core/control/care.h): closed forms, the Riccati equation written here, random
// systems, refusals, journal note 2's servo design for the traction drive, and the
// doubling method against Laub's Schur method.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/control/care.h"
#include "core/control/traction_drive.h"
#include "tests/support/error_message.h"

using namespace modalab::core::control;

namespace {

// The CARE's defining equation, written here rather than taken from care_residual:
// ‖AᵀX + XA − X B R⁻¹ Bᵀ X + Q‖_F normalised by ‖Q‖ + 2‖A‖‖X‖ + ‖X‖²‖G‖.
double defining_residual(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                         const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                         const Eigen::MatrixXd& X) {
  const Eigen::MatrixXd G = B * R.llt().solve(B.transpose());
  const Eigen::MatrixXd Res = A.transpose() * X + X * A - X * G * X + Q;
  return Res.norm() / (Q.norm() + 2 * A.norm() * X.norm() + X.squaredNorm() * G.norm());
}

void expect_invariants(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& Q,
                       const Eigen::MatrixXd& R, const LqrResult& r, double tol = 1e-12) {
  const Eigen::Index n = A.rows();
  EXPECT_LE(r.residual, tol);
  // The defining equation, computed here, and care_residual's own recomputation.
  EXPECT_LE(defining_residual(A, B, Q, R, r.S), tol);
  EXPECT_LE(care_residual(A, B, Q, R, r.S), tol);
  EXPECT_EQ((r.S - r.S.transpose()).norm(), 0.0);  // symmetrised exactly
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(r.S, Eigen::EigenvaluesOnly);
  EXPECT_GE(es.eigenvalues()(0), -1e-10 * std::max(1.0, es.eigenvalues().cwiseAbs().maxCoeff()));
  // K = R⁻¹ Bᵀ S and the closed loop A − BK is stable.
  EXPECT_LE((R * r.K - B.transpose() * r.S).norm(), 1e-12 * (R.norm() * r.K.norm() + 1e-300) * 10);
  const Eigen::VectorXcd cl = Eigen::EigenSolver<Eigen::MatrixXd>(A - B * r.K, false).eigenvalues();
  EXPECT_LT(cl.real().maxCoeff(), 0);
  ASSERT_EQ(r.closed_loop_eigenvalues.size(), n);
  EXPECT_LT(r.closed_loop_eigenvalues.real().maxCoeff(), 0);
}

// Sorted by real part then imaginary part.
std::vector<std::complex<double>> sorted(const Eigen::VectorXcd& v) {
  std::vector<std::complex<double>> s(v.data(), v.data() + v.size());
  std::sort(s.begin(), s.end(), [](auto a, auto b) {
    return std::abs(a.imag()) != std::abs(b.imag()) ? std::abs(a.imag()) > std::abs(b.imag())
                                                    : a.real() < b.real();
  });
  return s;
}

}  // namespace

TEST(Lqr, ScalarClosedForm) {
  // x' = a x + b u, cost ∫ q x² + r u²: X = r (a + sqrt(a² + b² q / r)) / b²,
  // closed-loop pole −sqrt(a² + b² q / r).
  for (double a : {-2.0, 0.0, 1.5}) {
    const double b = 0.7, q = 3.0, rr = 0.2;
    Eigen::MatrixXd A(1, 1), B(1, 1), Q(1, 1), R(1, 1);
    A << a;
    B << b;
    Q << q;
    R << rr;
    LqrResult r = lqr(A, B, Q, R);
    const double s = std::sqrt(a * a + b * b * q / rr);
    EXPECT_NEAR(r.S(0, 0), rr * (a + s) / (b * b), 1e-13 * r.S(0, 0));
    EXPECT_NEAR(r.K(0, 0), b * r.S(0, 0) / rr, 1e-13 * r.K(0, 0));
    EXPECT_NEAR(r.closed_loop_eigenvalues(0).real(), -s, 1e-13 * s);
    expect_invariants(A, B, Q, R, r);
  }
}

TEST(Lqr, DoubleIntegratorClosedForm) {
  // x1' = x2, x2' = u, Q = diag(q, 0), R = r: with w = (q/r)^{1/4},
  // X = r [√2 w³, w²; w², √2 w], K = [w², √2 w], poles w(−1 ± j)/√2.
  const double q = 4.0, rr = 0.25, w = std::pow(q / rr, 0.25);
  Eigen::MatrixXd A(2, 2), B(2, 1), Q = Eigen::MatrixXd::Zero(2, 2), R(1, 1);
  A << 0, 1, 0, 0;
  B << 0, 1;
  Q(0, 0) = q;
  R << rr;
  LqrResult r = lqr(A, B, Q, R);
  Eigen::MatrixXd X(2, 2);
  X << std::sqrt(2.0) * w * w * w, w * w, w * w, std::sqrt(2.0) * w;
  X *= rr;
  EXPECT_LT((r.S - X).norm(), 1e-13 * X.norm());
  EXPECT_NEAR(r.K(0, 0), w * w, 1e-13 * w * w);
  EXPECT_NEAR(r.K(0, 1), std::sqrt(2.0) * w, 1e-13 * w);
  for (auto z : sorted(r.closed_loop_eigenvalues)) {
    EXPECT_NEAR(z.real(), -w / std::sqrt(2.0), 1e-12 * w);
    EXPECT_NEAR(std::abs(z.imag()), w / std::sqrt(2.0), 1e-12 * w);
  }
  expect_invariants(A, B, Q, R, r);
}

TEST(Lqr, RandomDenseSystems) {
  std::mt19937 g(42);
  std::normal_distribution<double> nd;
  for (int n : {10, 20, 50, 100}) {
    const int m = std::max(1, n / 5);
    Eigen::MatrixXd A(n, n), B(n, m), C(n / 2, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) A(i, j) = nd(g) / std::sqrt(double(n));
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < m; ++j) B(i, j) = nd(g);
    for (int i = 0; i < n / 2; ++i)
      for (int j = 0; j < n; ++j) C(i, j) = nd(g);
    const Eigen::MatrixXd Q = C.transpose() * C;  // rank n/2: only PSD
    Eigen::MatrixXd R = Eigen::MatrixXd::Identity(m, m);
    R(0, 0) = 3;
    LqrResult r = lqr(A, B, Q, R);
    SCOPED_TRACE("n = " + std::to_string(n));
    expect_invariants(A, B, Q, R, r);
    std::cout << "  n = " << n << ": Schur residual " << r.schur_residual << ", refined "
              << r.residual << " after " << r.refinement_steps << " Newton step(s), rcond(U11) "
              << r.u11_rcond << "\n";
  }
}

TEST(Lqr, RefusesWhatHasNoStabilisingSolution) {
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(2, 2);
  A(0, 0) = 1;   // unstable
  A(1, 1) = -1;  // stable
  auto message = [](auto f) { return modalab::test::error_message([&] { f(); }); };
  // Not stabilisable: the unstable mode x1 gets no input.
  Eigen::MatrixXd B(2, 1);
  B << 0, 1;
  std::string m =
      message([&] { lqr(A, B, Eigen::MatrixXd::Identity(2, 2), Eigen::MatrixXd::Identity(1, 1)); });
  EXPECT_NE(m.find("not stabilisable"), std::string::npos) << m;
  EXPECT_NE(m.find("uncontrollable"), std::string::npos) << m;
  EXPECT_NE(m.find("1"), std::string::npos) << m;
  // Not detectable: Q does not see the unstable mode.
  Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(2, 2);
  Q(1, 1) = 1;
  m = message([&] { lqr(A, Eigen::MatrixXd::Identity(2, 2), Q, Eigen::MatrixXd::Identity(2, 2)); });
  EXPECT_NE(m.find("not detectable"), std::string::npos) << m;
  // The same, hidden by a rotation of the coordinates.
  Eigen::MatrixXd V(2, 2);
  V << std::cos(0.3), -std::sin(0.3), std::sin(0.3), std::cos(0.3);
  m = message([&] {
    lqr(V * A * V.transpose(), Eigen::MatrixXd::Identity(2, 2), V * Q * V.transpose(),
        Eigen::MatrixXd::Identity(2, 2));
  });
  EXPECT_NE(m.find("not detectable"), std::string::npos) << m;
  // R not positive definite; R not symmetric; Q not positive semidefinite; shapes.
  Eigen::MatrixXd R = Eigen::MatrixXd::Identity(2, 2);
  R(1, 1) = 0;
  m = message([&] { lqr(A, Eigen::MatrixXd::Identity(2, 2), Eigen::MatrixXd::Identity(2, 2), R); });
  EXPECT_NE(m.find("R is not positive definite"), std::string::npos) << m;
  R(1, 1) = -1;
  m = message([&] { lqr(A, Eigen::MatrixXd::Identity(2, 2), Eigen::MatrixXd::Identity(2, 2), R); });
  EXPECT_NE(m.find("R is not positive definite"), std::string::npos) << m;
  R << 1, 0.5, 0, 1;
  m = message([&] { lqr(A, Eigen::MatrixXd::Identity(2, 2), Eigen::MatrixXd::Identity(2, 2), R); });
  EXPECT_NE(m.find("R is not symmetric"), std::string::npos) << m;
  m = message([&] {
    lqr(A, Eigen::MatrixXd::Identity(2, 2), -Eigen::MatrixXd::Identity(2, 2),
        Eigen::MatrixXd::Identity(2, 2));
  });
  EXPECT_NE(m.find("Q is not positive semidefinite"), std::string::npos) << m;
  m = message([&] { lqr(A, B, Eigen::MatrixXd::Identity(3, 3), Eigen::MatrixXd::Identity(1, 1)); });
  EXPECT_NE(m.find("Q is 3x3"), std::string::npos) << m;
  StateSpace d;
  d.A = A;
  d.B = B;
  d.C = Eigen::MatrixXd::Identity(2, 2);
  d.D = Eigen::MatrixXd::Zero(2, 1);
  d.dt = 0.1;
  EXPECT_THROW(lqr(d, Eigen::MatrixXd::Identity(2, 2), Eigen::MatrixXd::Identity(1, 1)),
               std::invalid_argument);
}

// --- Journal note 2: LQR servo with R_x = diag(0,0,0,0,1,0,1,0), R_u = diag(0.05, 0.05) ---

namespace {
Eigen::MatrixXd note_Q() {
  Eigen::VectorXd d(8);
  d << 0, 0, 0, 0, 1, 0, 1, 0;
  return d.asDiagonal();
}
Eigen::MatrixXd note_R() { return 0.05 * Eigen::MatrixXd::Identity(2, 2); }

// The note's closed-loop eigenvalues: −0.03 ± j677.10, −0.02 ± j659.48 (flexible pairs,
// "unchanged") and −s ± j s twice, s the rigid-body figure.
void expect_closed_loop(const LqrResult& r, double s, double s_tol, bool flexible_unchanged) {
  auto v = sorted(r.closed_loop_eigenvalues);
  ASSERT_EQ(v.size(), 8u);
  EXPECT_NEAR(std::abs(v[0].imag()), 677.10, 0.005);
  EXPECT_NEAR(std::abs(v[2].imag()), 659.48, 0.005);
  if (flexible_unchanged) {
    EXPECT_NEAR(v[0].real(), -0.03, 0.005);
    EXPECT_NEAR(v[2].real(), -0.02, 0.005);
  }
  for (int i = 4; i < 8; ++i) {
    EXPECT_NEAR(v[size_t(i)].real(), -s, s_tol) << v[size_t(i)];
    EXPECT_NEAR(std::abs(v[size_t(i)].imag()), s, s_tol) << v[size_t(i)];
  }
}
}  // namespace

TEST(TractionDriveLqr, SiUnitsGiveSevenPointOhSeven) {
  const StateSpace s = traction_drive_model({});
  LqrResult r = lqr(s, note_Q(), note_R());
  expect_invariants(s.A, s.B, note_Q(), note_R(), r);
  EXPECT_GE(r.refinement_steps, 1);  // the Schur solution's K is off by ~7e-6 relative
  for (auto z : sorted(r.closed_loop_eigenvalues)) std::cout << "  SI: " << z << "\n";
  std::cout << "  residual " << r.residual << " (Schur " << r.schur_residual << "), "
            << r.refinement_steps << " Newton step(s)\n";
  // The rigid-body poles: −7.072 ± j7.071 and −7.072 ± j7.070. In SI the flexible pairs
  // keep their frequencies but gain damping (−0.078, −0.080), unlike the note's.
  expect_closed_loop(r, 7.07, 0.005, /*flexible_unchanged=*/false);
}

TEST(TractionDriveLqr, TorquesInOunceInchesGiveTheNotesFigure) {
  // The note's figure −0.59 ± j0.59 follows when the motor torques are in oz·in
  // (1 oz·in = 7.0615518e-3 N·m; the note's "7×10⁻³ N·m" motor torque is 1 oz·in): the
  // weights R_u = 0.05 then act on u in oz·in. In SI that is R_u = 0.05·c² with
  // c = 141.6119 oz·in per N·m, and every closed-loop pole of the rigid part scales by
  // c^{-1/2}: 7.07/√141.6 = 0.594.
  const double oz_in = 7.0615518e-3;  // N·m
  StateSpace s = traction_drive_model({});
  s.B *= oz_in;  // u in oz·in
  LqrResult r = lqr(s, note_Q(), note_R());
  expect_invariants(s.A, s.B, note_Q(), note_R(), r);
  for (auto z : sorted(r.closed_loop_eigenvalues)) std::cout << "  oz·in: " << z << "\n";
  // Computed: −0.5954 ± j0.5931 and −0.5954 ± j0.5930; flexible pairs −0.0253 ± j677.10,
  // −0.0248 ± j659.48 (print as the note's, "unchanged"). The imaginary parts print as
  // the note's 0.59, the real parts as 0.60 (0.0004 past the rounding boundary; the
  // rigid part's open-loop damping −0.075 1/s shifts them, so they are not exactly
  // 7.07/√c): hence the tolerance 0.006.
  expect_closed_loop(r, 0.59, 0.006, /*flexible_unchanged=*/true);
  // The same design expressed in SI: the gain in N·m per state unit solves the CARE with
  // R_u = 0.05·c² (N·m)⁻², and is the oz·in gain times oz_in.
  const StateSpace si = traction_drive_model({});
  const Eigen::MatrixXd R_si = note_R() / (oz_in * oz_in);
  LqrResult rs = lqr(si, note_Q(), R_si);
  expect_invariants(si.A, si.B, note_Q(), R_si, rs);
  EXPECT_LT((rs.K - r.K * oz_in).norm(), 1e-8 * rs.K.norm());
}

TEST(Lqr, NewtonRefinementImprovesAnUnbalancedSchurSolution) {
  // Without Hamiltonian balancing the traction drive (‖G‖/‖Q‖ ≈ 1e9) gives a poorer Schur
  // solution; the Newton-Kleinman steps (private Lyapunov solver) must bring it back.
  const StateSpace s = traction_drive_model({});
  LqrOptions o;
  o.care.scale_hamiltonian = false;
  o.care.refinement_target = 0;
  o.care.max_refinement_steps = 3;
  LqrResult r = lqr(s, note_Q(), note_R(), o);
  std::cout << "  unbalanced: Schur residual " << r.schur_residual << ", after "
            << r.refinement_steps << " Newton step(s) " << r.residual << "\n";
  EXPECT_LE(r.residual, r.schur_residual);
  expect_invariants(s.A, s.B, note_Q(), note_R(), r);
  LqrOptions ob;
  ob.care.refinement_target = 0;
  ob.care.max_refinement_steps = 3;
  LqrResult balanced = lqr(s, note_Q(), note_R(), ob);
  LqrResult plain = lqr(s, note_Q(), note_R());
  std::cout << "  balanced+Newton steps " << balanced.refinement_steps << " residual "
            << balanced.residual << "; |K_unbal - K_bal+N|/|K| "
            << (r.K - balanced.K).norm() / balanced.K.norm() << "; |K_bal - K_bal+N|/|K| "
            << (plain.K - balanced.K).norm() / balanced.K.norm() << "\n";
  EXPECT_LT((r.K - balanced.K).norm(), 1e-12 * balanced.K.norm());
  EXPECT_LT((plain.K - balanced.K).norm(), 1e-12 * balanced.K.norm());  // default refines
}

// ---- Structure-preserving doubling against the Schur method ------------------------------

namespace {

struct CareCase {
  std::string name;
  Eigen::MatrixXd A, B, Q, R;
};

std::vector<CareCase> doubling_cases() {
  std::vector<CareCase> cases;
  std::mt19937 g(6);
  std::normal_distribution<double> nd;
  for (int n : {10, 50, 200}) {
    const int m = std::max(1, n / 10);
    CareCase c{"dense n = " + std::to_string(n),
               Eigen::MatrixXd(n, n),
               Eigen::MatrixXd(n, m),
               {},
               Eigen::MatrixXd::Identity(m, m)};
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) c.A(i, j) = nd(g) / std::sqrt(double(n));
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < m; ++j) c.B(i, j) = nd(g);
    Eigen::MatrixXd C(n / 2, n);
    for (int i = 0; i < n / 2; ++i)
      for (int j = 0; j < n; ++j) C(i, j) = nd(g);
    c.Q = C.transpose() * C;  // rank n/2: only positive semidefinite
    cases.push_back(c);
  }
  // A lightly damped structure in modal coordinates (ω_k = k rad/s, ζ = 0.005), 2 inputs.
  const int modes = 30, n = 2 * modes;
  CareCase s{"modal n = 60", Eigen::MatrixXd::Zero(n, n), Eigen::MatrixXd(n, 2),
             Eigen::MatrixXd::Identity(n, n), Eigen::MatrixXd::Identity(2, 2)};
  for (int k = 0; k < modes; ++k) {
    const double w = k + 1.0;
    s.A.block(2 * k, 2 * k, 2, 2) << 0, 1, -w * w, -2 * 0.005 * w;
  }
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < 2; ++j) s.B(i, j) = nd(g);
  cases.push_back(s);
  // Journal note 2's traction drive: a rigid-body mode and ‖G‖/‖Q‖ ≈ 1e9.
  const StateSpace td = traction_drive_model({});
  cases.push_back({"traction drive", td.A, td.B, note_Q(), note_R()});
  return cases;
}

}  // namespace

TEST(CareDoubling, AgreesWithTheSchurMethodAndSolvesTheEquation) {
  for (const CareCase& c : doubling_cases()) {
    SCOPED_TRACE(c.name);
    CareOptions schur, doubling;
    schur.method = CareMethod::kSchur;
    doubling.method = CareMethod::kDoubling;
    const CareResult d = solve_care(c.A, c.B, c.Q, c.R, doubling);
    const CareResult s = solve_care(c.A, c.B, c.Q, c.R, schur);
    ASSERT_EQ(d.method, CareMethod::kDoubling) << d.fallback;
    EXPECT_TRUE(d.fallback.empty());
    EXPECT_EQ(s.method, CareMethod::kSchur);
    EXPECT_GT(d.doubling_steps, 0);
    EXPECT_GT(d.doubling_shift, 0);
    // The bar: normalised residual ≤ 1e-12, X symmetric positive semidefinite.
    EXPECT_LE(defining_residual(c.A, c.B, c.Q, c.R, d.X), 1e-12);
    EXPECT_EQ((d.X - d.X.transpose()).norm(), 0.0);
    const Eigen::VectorXd ev =
        Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(d.X, Eigen::EigenvaluesOnly).eigenvalues();
    EXPECT_GE(ev(0), -1e-10 * ev.cwiseAbs().maxCoeff());
    // The stabilising solution is unique: both methods find it, to its conditioning.
    EXPECT_LE((d.X - s.X).norm(), 1e-9 * s.X.norm());
    const Eigen::VectorXcd cl = Eigen::EigenSolver<Eigen::MatrixXd>(
                                    c.A - c.B * c.R.llt().solve(c.B.transpose()) * d.X, false)
                                    .eigenvalues();
    EXPECT_LT(cl.real().maxCoeff(), 0);
    EXPECT_LT(d.max_closed_loop_real, 0);
    std::cout << "  " << c.name << ": " << d.doubling_steps << " doubling steps (shift "
              << d.doubling_shift << "), residual " << d.schur_residual << " -> " << d.residual
              << ", |X_d - X_s|/|X| " << (d.X - s.X).norm() / s.X.norm() << "\n";
  }
}

TEST(CareDoubling, FallsBackToTheSchurMethodAndSaysWhy) {
  const CareCase c = doubling_cases()[1];
  CareOptions o;
  o.max_doubling_steps = 1;  // far too few for convergence
  const CareResult r = solve_care(c.A, c.B, c.Q, c.R, o);
  EXPECT_EQ(r.method, CareMethod::kSchur);
  EXPECT_NE(r.fallback.find("no convergence in 1 doubling steps"), std::string::npos) << r.fallback;
  EXPECT_LE(defining_residual(c.A, c.B, c.Q, c.R, r.X), 1e-12);
}

TEST(CareDoubling, BadOptionsAreRefused) {
  const CareCase c = doubling_cases()[0];
  CareOptions o;
  o.max_doubling_steps = 0;
  EXPECT_THROW(solve_care(c.A, c.B, c.Q, c.R, o), std::invalid_argument);
  o = {};
  o.doubling_tolerance = 0;
  EXPECT_THROW(solve_care(c.A, c.B, c.Q, c.R, o), std::invalid_argument);
  o.doubling_tolerance = std::nan("");
  EXPECT_THROW(solve_care(c.A, c.B, c.Q, c.R, o), std::invalid_argument);
}

namespace {
// A lightly damped structure in modal coordinates: modes ω_k = k rad/s, ζ = 0.005, blocks
// [0 1; −ω² −2ζω] (1×1 blocks −1 after them: first-order lags), m random inputs.
CareCase modal_structure(const std::string& name, int modes, int lags, int m, unsigned seed) {
  std::mt19937 g(seed);
  std::normal_distribution<double> nd;
  const int n = 2 * modes + lags;
  CareCase c{name, Eigen::MatrixXd::Zero(n, n), Eigen::MatrixXd(n, m),
             Eigen::MatrixXd::Identity(n, n), Eigen::MatrixXd::Identity(m, m)};
  for (int k = 0; k < modes; ++k) {
    const double w = k + 1.0;
    c.A.block(2 * k, 2 * k, 2, 2) << 0, 1, -w * w, -2 * 0.005 * w;
  }
  for (int k = 0; k < lags; ++k) c.A(2 * modes + k, 2 * modes + k) = -1.0 - k;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < m; ++j) c.B(i, j) = nd(g);
  return c;
}
}  // namespace

// kModalNewton (chosen by the default kAuto for these): the defining equation written
// here, X symmetric positive semidefinite and stabilising, and the same X as Laub's Schur
// method, on structures with one or two inputs, lags among the modes, a dense state
// weight and a non-identity R.
TEST(CareModalNewton, SolvesTheEquationAsTheSchurMethodDoes) {
  std::vector<CareCase> cases = {modal_structure("30 modes, m = 2", 30, 0, 2, 11),
                                 modal_structure("25 modes and 3 lags, m = 1", 25, 3, 1, 12),
                                 modal_structure("40 modes, m = 2", 40, 0, 2, 13)};
  {
    CareCase c = modal_structure("20 modes, dense Q, R = diag(2, 0.5)", 20, 1, 2, 14);
    std::mt19937 g(15);
    std::normal_distribution<double> nd;
    Eigen::MatrixXd F(c.A.rows(), c.A.rows());
    for (Eigen::Index i = 0; i < F.rows(); ++i)
      for (Eigen::Index j = 0; j < F.cols(); ++j) F(i, j) = nd(g);
    c.Q = F.transpose() * F / double(F.rows());
    c.R = Eigen::Vector2d(2.0, 0.5).asDiagonal();
    cases.push_back(c);
  }
  for (const CareCase& c : cases) {
    SCOPED_TRACE(c.name);
    CareOptions schur;
    schur.method = CareMethod::kSchur;
    const CareResult r = solve_care(c.A, c.B, c.Q, c.R);
    const CareResult s = solve_care(c.A, c.B, c.Q, c.R, schur);
    ASSERT_EQ(r.method, CareMethod::kModalNewton) << r.fallback;
    EXPECT_TRUE(r.fallback.empty()) << r.fallback;
    EXPECT_GT(r.modal_newton_steps, 1);
    // AᵀX + XA − X B R⁻¹ Bᵀ X + Q = 0, normalised as the bar (≤ 1e-12).
    const Eigen::MatrixXd G = c.B * c.R.llt().solve(c.B.transpose());
    const Eigen::MatrixXd residual = c.A.transpose() * r.X + r.X * c.A - r.X * G * r.X + c.Q;
    EXPECT_LE(
        residual.norm() / (c.Q.norm() + 2 * c.A.norm() * r.X.norm() + r.X.squaredNorm() * G.norm()),
        1e-12);
    EXPECT_EQ((r.X - r.X.transpose()).norm(), 0.0);
    const Eigen::VectorXd ev =
        Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(r.X, Eigen::EigenvaluesOnly).eigenvalues();
    EXPECT_GE(ev(0), -1e-10 * ev.cwiseAbs().maxCoeff());
    const Eigen::VectorXcd cl =
        Eigen::EigenSolver<Eigen::MatrixXd>(c.A - G * r.X, false).eigenvalues();
    EXPECT_LT(cl.real().maxCoeff(), 0);
    EXPECT_LT(r.max_closed_loop_real, 0);
    // The stabilising solution is unique: both methods find it, to its conditioning.
    EXPECT_LE((r.X - s.X).norm(), 1e-9 * s.X.norm());
    std::cout << "  " << c.name << ": " << r.modal_newton_steps << " Newton steps, residual "
              << r.residual << ", |X_n - X_s|/|X| " << (r.X - s.X).norm() / s.X.norm() << "\n";
  }
}

TEST(CareModalNewton, AnythingElseGoesToTheDoublingAndSaysWhy) {
  CareOptions o;
  o.method = CareMethod::kModalNewton;
  // A coupled (not block-diagonal) A.
  CareCase c = modal_structure("coupled", 10, 0, 2, 21);
  c.A(0, 5) = 0.1;
  CareResult r = solve_care(c.A, c.B, c.Q, c.R, o);
  EXPECT_EQ(r.method, CareMethod::kDoubling);
  EXPECT_NE(r.fallback.find("not a stable structure in modal coordinates"), std::string::npos)
      << r.fallback;
  EXPECT_LE(defining_residual(c.A, c.B, c.Q, c.R, r.X), 1e-12);
  // A rigid-body mode (K = 0 does not stabilise): kAuto takes the doubling, silently.
  CareCase rigid = modal_structure("rigid", 10, 0, 2, 22);
  rigid.A.block(0, 0, 2, 2) << 0, 1, 0, 0;
  r = solve_care(rigid.A, rigid.B, rigid.Q, rigid.R);
  EXPECT_EQ(r.method, CareMethod::kDoubling);
  EXPECT_TRUE(r.fallback.empty()) << r.fallback;
  EXPECT_LE(defining_residual(rigid.A, rigid.B, rigid.Q, rigid.R, r.X), 1e-12);
  // Three inputs: beyond its reach (the doubling is faster there).
  CareCase wide = modal_structure("m = 3", 10, 0, 3, 23);
  r = solve_care(wide.A, wide.B, wide.Q, wide.R, o);
  EXPECT_EQ(r.method, CareMethod::kDoubling);
  EXPECT_NE(r.fallback.find("more than 2 inputs"), std::string::npos) << r.fallback;
  // One Newton step allowed: no convergence, and the doubling takes over.
  CareOptions one;
  one.max_modal_newton_steps = 1;
  const CareCase m2 = modal_structure("one step", 10, 0, 2, 24);
  r = solve_care(m2.A, m2.B, m2.Q, m2.R, one);
  EXPECT_EQ(r.method, CareMethod::kDoubling);
  EXPECT_NE(r.fallback.find("no convergence in 1 modal Newton steps"), std::string::npos)
      << r.fallback;
  EXPECT_LE(defining_residual(m2.A, m2.B, m2.Q, m2.R, r.X), 1e-12);
  CareOptions bad;
  bad.max_modal_newton_steps = 0;
  EXPECT_THROW(solve_care(m2.A, m2.B, m2.Q, m2.R, bad), std::invalid_argument);
}
