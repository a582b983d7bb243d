// Modal truncation, Skelton's component costs, and the journal note "Model Reduction for
// Flexible Structures: Test Data Approach" (Eqs. 1-4).
//
// The note's indices (per resonance i, read off an FRF):
//   γ_i = 0.5·Y_i                       Eq. (2), Y_i = ‖H(jω_i)‖ at the natural frequency
//   σ_i² = 0.5·ζ_iω_i·Y_i²              Eq. (3)
//   σ_i = γ_i·√Δ_i,  Δ_i = 2ζ_iω_i      Eq. (4), Δ_i the half-power bandwidth
// Eq. (1) (Gramians of a lightly damped mode ≈ diag(‖b_i‖²/4ζ_iω_i)·I₂ and
// Y_i²ζ_iω_i/‖b_i‖²·I₂) gives γ_i² = Y_i²/4.
//
// MIMO: Y_i is taken as the spectral norm ‖H(jω_i)‖₂ (largest singular value). Near a
// lightly damped resonance H(jω_i) ≈ c_i b_iᵀ/(2ζ_iω_i) (velocity output, mass-normalised
// mode) is rank one, so its spectral norm is ‖b_i‖‖c_i‖/(2ζ_iω_i) = 2·γ_i, which is what
// Eq. (1) needs (‖b_i‖ and "the norm of the output" are Euclidean norms in the note's
// appendix); the Frobenius norm agrees for a rank-one residue but also picks up the
// off-resonance modes in every other direction.
//
// The √2 between Skelton's modal cost and the note's σ_i. One mode
//   q̈ + 2ζωq̇ + ω²q = bᵀu,  y = c·q̇,  x = [q; q̇],
//   A = [0 1; −ω² −2ζω], B = [0; bᵀ], C = [0 c]:
//   P = ‖b‖²/(4ζω)·diag(1/ω², 1),  Q = ‖c‖²/(4ζω)·diag(ω², 1),
// so both Hankel singular values are exactly γ = ‖b‖‖c‖/(4ζω), and H(jω) = c bᵀ/(2ζω):
// Y = 2γ, the note's Eq. (2) holds exactly here (for displacement output y = c·q to O(ζ)).
// The mode's H2 norm (Skelton's cost of the mode, the output variance for unit white
// noise, tr(C P Cᵀ)) is
//   ‖G‖₂² = ‖c‖²‖b‖²/(4ζω) = 4ζω·γ² = 2·Δ·γ²,   i.e.  ‖G‖₂ = √2·γ·√Δ,
// while Eq. (3) gives σ² = 0.5ζω·(2γ)² = Δ·γ²: exactly half. In any basis: in balanced
// coordinates of the mode both Gramians are γI₂, so ‖G‖₂² = γ‖C_b‖_F², and the trace of the
// balanced Lyapunov equation, 2γ·tr(A_b) + ‖C_b‖_F² = 0 with tr(A_b) = −2ζω, gives
// ‖C_b‖_F² = 4ζωγ. The mode has two state coordinates and the note indexes HSVs and costs
// per state (i = 1..42 for 21 modes): Skelton's component cost of a coordinate is
// [X CᵀC]_kk, and the two coordinates of a balanced lightly damped mode carry the mode's
// ‖G‖₂² in equal halves (on average: with equal HSVs the balanced basis is only fixed up to
// a rotation). So the note's σ_i is the cost of one state, and the mode's cost is √2·σ_i.
// CostConvention offers both: kNotePerState (σ = γ√Δ = ‖G_i‖₂/√2) and kModeH2 (‖G_i‖₂).
#include "core/reduction/modal.h"

#include <lapacke.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <string>

#include "core/detail/format.h"
#include "core/linalg/diagonal_blocks.h"

namespace modalab::core::reduction {
namespace {

using Index = Eigen::Index;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Rightmost eigenvalue of a 1×1 or 2×2 block, with Im ≥ 0.
std::complex<double> block_pole(const Matrix& Ai) {
  if (Ai.rows() == 1) return {Ai(0, 0), 0};
  const double tr = Ai.trace(), det = Ai.determinant();
  const double disc = 0.25 * tr * tr - det;
  if (disc < 0) return {0.5 * tr, std::sqrt(-disc)};
  return {0.5 * tr + std::sqrt(disc), 0};
}

StateSpace gather(const StateSpace& sys, const std::vector<ModalBlock>& blocks,
                  const std::vector<int>& which) {
  Index nr = 0;
  for (int i : which) nr += blocks[size_t(i)].size;
  StateSpace r;
  r.A = Matrix::Zero(nr, nr);
  r.B.resize(nr, sys.m());
  r.C.resize(sys.p(), nr);
  Index at = 0;
  for (int i : which) {
    const ModalBlock& b = blocks[size_t(i)];
    r.A.block(at, at, b.size, b.size) = sys.A.block(b.first, b.first, b.size, b.size);
    r.B.middleRows(at, b.size) = sys.B.middleRows(b.first, b.size);
    r.C.middleCols(at, b.size) = sys.C.middleCols(b.first, b.size);
    if (!sys.states.empty())
      for (int k = 0; k < b.size; ++k) r.states.push_back(sys.states[size_t(b.first + k)]);
    at += b.size;
  }
  r.D = sys.D;
  r.inputs = sys.inputs;
  r.outputs = sys.outputs;
  return r;
}

}  // namespace

std::vector<ModalBlock> modal_blocks(const Matrix& A, double relative_tolerance) {
  if (A.rows() != A.cols())
    throw std::invalid_argument("modal model: A is " + std::to_string(A.rows()) + "x" +
                                std::to_string(A.cols()) + ", must be square");
  if (!A.allFinite()) throw std::invalid_argument("modal model: A has NaN or Inf entries");
  const Index n = A.rows();
  const double thr = relative_tolerance * (n ? A.cwiseAbs().maxCoeff() : 0.0);
  const linalg::DiagonalBlocks d = linalg::diagonal_blocks(A, thr);
  if (d.coupling) {
    const auto [r, c] = *d.coupling;
    std::ostringstream s;
    s << "modal model: A is not block diagonal with 1x1/2x2 blocks: A(" << r << "," << c
      << ") = " << A(r, c) << " couples states " << r << " and " << c;
    throw std::invalid_argument(s.str());
  }
  std::vector<ModalBlock> blocks;
  for (const linalg::DiagonalBlock& b : d.blocks) blocks.push_back({int(b.first), int(b.size)});
  return blocks;
}

namespace {
// The 2×2 block's natural frequency |λ| (√det for a complex pair), or the 1×1 block's |a|.
double block_frequency(const Matrix& A, Index i, Index size) {
  return size == 1 ? std::abs(A(i, i)) : std::sqrt(std::abs(A.block(i, i, 2, 2).determinant()));
}
}  // namespace

StateSpace modal_form(const StateSpace& sys, double max_eigenvector_condition) {
  return modal_form_with_condition(sys, max_eigenvector_condition).system;
}

ModalForm modal_form_with_condition(const StateSpace& sys, double max_eigenvector_condition,
                                    const linalg::RealSchur* schur) {
  sys.validate_continuous("modal_form");
  if (schur) linalg::check_schur_of(*schur, sys.n(), "modal_form");
  if (!(max_eigenvector_condition >= 1))
    throw std::invalid_argument("modal_form: the largest eigenvector condition number accepted (" +
                                detail::number(max_eigenvector_condition) + ") is not ≥ 1");
  ModalForm out;
  StateSpace& r = out.system;
  r = sys;
  r.states.clear();
  const Index n = sys.n();
  if (n == 0) return out;
  // Already modal (test data, modal_state_space): block diagonal with 1×1 blocks and 2×2
  // blocks of complex pairs. Kept as it is: no eigendecomposition.
  const linalg::DiagonalBlocks d = linalg::diagonal_blocks(sys.A);
  bool modal = !d.coupling;
  for (const linalg::DiagonalBlock& b : d.blocks)
    if (b.size == 2) {
      const auto B2 = sys.A.block(b.first, b.first, 2, 2);
      modal = modal && B2.trace() * B2.trace() / 4 - B2.determinant() < 0;  // a complex pair
    }
  std::vector<std::pair<Index, Index>> blocks;  // (first state, size)
  for (const linalg::DiagonalBlock& b : d.blocks) blocks.emplace_back(b.first, b.size);
  if (!modal) {
    // LAPACK's dgeev (Hessenberg form and eigenvectors through OpenBLAS: n = 1000 in about
    // a second, where Eigen's single-threaded EigenSolver and a JacobiSVD for the
    // condition number took 12 s), or the eigenvectors of a Schur form at hand. Complex
    // pairs come as V(:, j) ± i V(:, j+1) for λ = wr ± i wi: A [u v] = [u v] [wr wi; −wi wr].
    Matrix V;
    Eigen::VectorXd wr(n), wi(n);
    if (schur) {
      V = linalg::eigenvectors(*schur);
      wr = schur->eigenvalues.real();
      wi = schur->eigenvalues.imag();
    } else {
      Matrix a = sys.A;
      V.resize(n, n);
      const lapack_int info =
          LAPACKE_dgeev(LAPACK_COL_MAJOR, 'N', 'V', lapack_int(n), a.data(), lapack_int(n),
                        wr.data(), wi.data(), nullptr, 1, V.data(), lapack_int(n));
      if (info != 0)
        throw std::runtime_error("modal_form: the eigenvalue iteration did not converge");
    }
    Matrix lu = V;
    std::vector<lapack_int> piv(static_cast<size_t>(n));
    const double vnorm = V.cwiseAbs().colwise().sum().maxCoeff();
    double rcond = 0;
    if (LAPACKE_dgetrf(LAPACK_COL_MAJOR, lapack_int(n), lapack_int(n), lu.data(), lapack_int(n),
                       piv.data()) != 0 ||
        LAPACKE_dgecon(LAPACK_COL_MAJOR, '1', lapack_int(n), lu.data(), lapack_int(n), vnorm,
                       &rcond) != 0)
      rcond = 0;
    if (!(rcond * max_eigenvector_condition > 1))
      throw std::invalid_argument(
          "modal_form: A is defective or nearly so (eigenvector condition number " +
          (rcond > 0 ? detail::number(1 / rcond) : std::string("infinite")) +
          ", 1-norm estimate), e.g. rigid-body Jordan blocks: give the modal model directly");
    out.eigenvector_condition = 1 / rcond;
    r.A = Matrix::Zero(n, n);
    blocks.clear();
    for (Index j = 0; j < n;) {
      if (wi(j) != 0.0 && j + 1 < n) {
        r.A.block(j, j, 2, 2) << wr(j), wi(j), -wi(j), wr(j);
        blocks.emplace_back(j, 2);
        j += 2;
      } else {
        r.A(j, j) = wr(j);
        blocks.emplace_back(j, 1);
        j += 1;
      }
    }
    r.B = sys.B;
    if (r.B.cols() > 0 &&
        LAPACKE_dgetrs(LAPACK_COL_MAJOR, 'N', lapack_int(n), lapack_int(r.B.cols()), lu.data(),
                       lapack_int(n), piv.data(), r.B.data(), lapack_int(n)) != 0)
      throw std::runtime_error("modal_form: LAPACK dgetrs: invalid argument");
    r.C = sys.C * V;
  }
  // The blocks in ascending natural frequency (a stable sort: equal ones keep their order),
  // so every report lists the modes from the lowest up whatever order the solver found them in.
  std::stable_sort(blocks.begin(), blocks.end(), [&](const auto& x, const auto& y) {
    return block_frequency(r.A, x.first, x.second) < block_frequency(r.A, y.first, y.second);
  });
  std::vector<Index> order;
  for (const auto& [first, size] : blocks)
    for (Index k = 0; k < size; ++k) order.push_back(first + k);
  r.A = Matrix(r.A(order, order));
  r.B = Matrix(r.B(order, Eigen::all));
  r.C = Matrix(r.C(Eigen::all, order));
  return out;
}

void check_modal_form_of(const ModalForm& modal, const StateSpace& sys, const std::string& who) {
  const StateSpace& g = modal.system;
  if (g.n() != sys.n() || g.m() != sys.m() || g.p() != sys.p())
    throw std::invalid_argument(who + ": the modal form is of another model (" +
                                std::to_string(g.n()) + " states, " + std::to_string(g.m()) +
                                " inputs, " + std::to_string(g.p()) + " outputs; the model " +
                                std::to_string(sys.n()) + ", " + std::to_string(sys.m()) + ", " +
                                std::to_string(sys.p()) + ")");
}

void ModalCostOptions::validate() const {
  if (std::isnan(stability_tolerance))
    throw std::invalid_argument("modal costs: stability_tolerance is NaN");
  if (!(block_tolerance >= 0))
    throw std::invalid_argument("modal costs: block_tolerance must be >= 0");
}

ModalCostResult modal_costs(const StateSpace& sys, const ModalCostOptions& options) {
  options.validate();
  sys.validate_continuous("modal_costs");
  const std::vector<ModalBlock> blocks = modal_blocks(sys.A, options.block_tolerance);
  const double tol = options.stability_tolerance < 0 ? default_stability_tolerance(sys.A)
                                                     : options.stability_tolerance;
  ModalCostResult res;
  res.convention = options.convention;
  for (const ModalBlock& b : blocks) {
    ModeIndex mi;
    mi.block = b;
    StateSpace bs;
    bs.A = sys.A.block(b.first, b.first, b.size, b.size);
    bs.B = sys.B.middleRows(b.first, b.size);
    bs.C = sys.C.middleCols(b.first, b.size);
    bs.D = Matrix::Zero(sys.p(), sys.m());
    mi.pole = block_pole(bs.A);
    if (b.size == 2 && bs.A.determinant() > 0) {
      mi.omega = std::sqrt(bs.A.determinant());
      mi.zeta = -bs.A.trace() / (2 * mi.omega);
    } else {
      mi.omega = std::abs(mi.pole);
      mi.zeta = mi.omega > 0 ? -mi.pole.real() / mi.omega : 0;
    }
    mi.unstable = !(mi.pole.real() < -tol);
    if (mi.unstable) {
      mi.hsv = Eigen::VectorXd::Constant(b.size, kInf);
      mi.cost = mi.h2_norm = kInf;
    } else {
      // Eq. (3)'s exact counterpart: Skelton's cost of the block with its own Gramian.
      LyapunovOptions lo;
      lo.compute_residual = false;
      const Matrix X = solve_continuous_lyapunov(bs.A, bs.B * bs.B.transpose(), lo).X;
      mi.h2_norm = std::sqrt(std::max((bs.C * X * bs.C.transpose()).trace(), 0.0));
      HsvOptions ho;
      ho.stability_tolerance = tol;
      mi.hsv = hankel_singular_values(bs, ho).hsv;
      mi.cost = options.convention == CostConvention::kModeH2
                    ? mi.h2_norm
                    : mi.h2_norm / std::sqrt(double(b.size));  // per state coordinate
    }
    res.modes.push_back(std::move(mi));
  }
  return res;
}

void ModalTruncationOptions::validate() const {
  costs.validate();
  if (order < -1)
    throw std::invalid_argument("modal truncation: order " + std::to_string(order) +
                                " (use -1 to choose by tolerance)");
  if (order < 0 && !(tolerance > 0))
    throw std::invalid_argument("modal truncation: give an order or a positive tolerance");
  if (frequency_points < 0)
    throw std::invalid_argument("modal truncation: frequency_points must be >= 0");
}

ModalTruncationResult modal_truncation(const StateSpace& sys,
                                       const ModalTruncationOptions& options) {
  options.validate();
  sys.validate_continuous("modal_truncation");
  if (options.order > sys.n())
    throw std::invalid_argument("modal truncation: order " + std::to_string(options.order) +
                                " exceeds the model's " + std::to_string(sys.n()) + " states");
  ModalTruncationResult r;
  r.indices = modal_costs(sys, options.costs);
  const auto& modes = r.indices.modes;
  const size_t nm = modes.size();
  std::vector<double> key(nm);
  int unstable_states = 0;
  for (size_t i = 0; i < nm; ++i) {
    const ModeIndex& mi = modes[i];
    if (mi.unstable) unstable_states += mi.block.size;
    key[i] = mi.unstable                              ? kInf
             : options.ranking == ModalRanking::kCost ? mi.cost
                                                      : (mi.hsv.size() ? mi.hsv.maxCoeff() : 0.0);
  }
  r.ranking.resize(nm);
  std::iota(r.ranking.begin(), r.ranking.end(), 0);
  std::stable_sort(r.ranking.begin(), r.ranking.end(),
                   [&](int a, int b) { return key[size_t(a)] > key[size_t(b)]; });
  if (options.order >= 0 && options.order < unstable_states)
    throw std::invalid_argument("modal truncation: order " + std::to_string(options.order) +
                                " is below the " + std::to_string(unstable_states) +
                                " unstable or rigid-body states, which are always kept");
  std::vector<char> keep(nm, 0);
  int states = 0;
  for (int i : r.ranking) {
    const bool k =
        options.order >= 0 ? states < options.order : key[size_t(i)] >= options.tolerance;
    if (modes[size_t(i)].unstable || k) {
      keep[size_t(i)] = 1;
      states += modes[size_t(i)].block.size;
    }
  }
  std::vector<int> dropped;
  std::vector<ModalBlock> blocks;
  for (size_t i = 0; i < nm; ++i) {
    blocks.push_back(modes[i].block);
    (keep[i] ? r.kept : dropped).push_back(int(i));
  }
  r.reduced = gather(sys, blocks, r.kept);
  r.order = int(r.reduced.n());

  // G − G_r is exactly the sum of the dropped blocks: evaluate it block-diagonally.
  if (options.frequency_points > 0 && !dropped.empty()) {
    StateSpace d = gather(sys, blocks, dropped);
    const Index m = sys.m(), p = sys.p();
    const FrequencyResponse fd(d.A, d.B, d.C, Matrix::Zero(p, m));
    const FrequencyResponse zero(Matrix(0, 0), Matrix(0, m), Matrix(p, 0), Matrix::Zero(p, m));
    Eigen::VectorXcd poles(Index(dropped.size()));
    for (size_t i = 0; i < dropped.size(); ++i) poles(Index(i)) = modes[size_t(dropped[i])].pole;
    const HinfErrorEstimate e =
        hinf_error_on_grid(fd, zero, frequency_grid(poles, options.frequency_points));
    r.hinf_error = e.value;
    r.hinf_frequency = e.frequency;
  } else {
    r.hinf_error = dropped.empty() ? 0 : kNaN;
  }
  return r;
}

TestDataResult test_data_indices(const std::vector<Resonance>& resonances,
                                 const TestDataOptions& options) {
  options.validate();
  TestDataResult r;
  r.convention = options.convention;
  for (size_t i = 0; i < resonances.size(); ++i) {
    const Resonance& z = resonances[i];
    const std::string at = "test-data indices: resonance " + std::to_string(i) + ": ";
    if (!(z.omega > 0) || !std::isfinite(z.omega))
      throw std::invalid_argument(at + "natural frequency " + detail::number(z.omega) +
                                  " rad/s must be positive and finite");
    if (!(z.zeta > 0) || !std::isfinite(z.zeta))
      throw std::invalid_argument(at + "damping ratio " + detail::number(z.zeta) +
                                  " must be positive and finite");
    if (!(z.peak_norm >= 0) || !std::isfinite(z.peak_norm))
      throw std::invalid_argument(at + "FRF norm " + detail::number(z.peak_norm) +
                                  " must be non-negative and finite");
    TestDataIndex t;
    t.resonance = z;
    t.hsv = 0.5 * z.peak_norm;                // Eq. (2)
    t.bandwidth = 2 * z.zeta * z.omega;       // Δ_i, Fig. 1
    t.cost = t.hsv * std::sqrt(t.bandwidth);  // Eq. (4)
    if (options.convention == CostConvention::kModeH2) t.cost *= std::sqrt(2.0);
    r.modes.push_back(t);
  }
  auto rank = [&](auto field) {
    std::vector<int> idx(r.modes.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::stable_sort(idx.begin(), idx.end(), [&](int a, int b) {
      return field(r.modes[size_t(a)]) > field(r.modes[size_t(b)]);
    });
    return idx;
  };
  r.rank_by_hsv = rank([](const TestDataIndex& t) { return t.hsv; });
  r.rank_by_cost = rank([](const TestDataIndex& t) { return t.cost; });
  return r;
}

std::vector<Resonance> resonances_from_model(const StateSpace& sys, double stability_tolerance,
                                             const ModalForm* modal) {
  sys.validate_continuous("resonances_from_model");
  if (std::isnan(stability_tolerance))
    throw std::invalid_argument("resonances_from_model: stability_tolerance is NaN");
  if (modal) check_modal_form_of(*modal, sys, "resonances_from_model");
  const double tol =
      stability_tolerance < 0 ? default_stability_tolerance(sys.A) : stability_tolerance;
  // The modal form's A is block diagonal, so its Schur form costs O(n²) (no QR algorithm)
  // and stays block diagonal: O(n·m) a frequency.
  constexpr double kMaxModalCondition = 1e6;
  const StateSpace& g =
      modal && modal->eigenvector_condition <= kMaxModalCondition ? modal->system : sys;
  const linalg::RealSchur s = linalg::real_schur(g.A);
  const FrequencyResponse fr(s, g);
  std::vector<Resonance> out;
  for (Index i = 0; i < s.eigenvalues.size(); ++i) {
    const std::complex<double> z = s.eigenvalues(i);
    if (!(z.imag() > 0) || !(z.real() < -tol)) continue;
    Resonance r;
    r.omega = std::abs(z);
    r.zeta = -z.real() / r.omega;
    r.peak_norm = spectral_norm(fr(r.omega));
    out.push_back(r);
  }
  std::sort(out.begin(), out.end(),
            [](const Resonance& a, const Resonance& b) { return a.omega < b.omega; });
  return out;
}

}  // namespace modalab::core::reduction
