// Covariance-driven SSI (Peeters & De Roeck 1999, "Reference-based stochastic subspace
// identification for output-only modal analysis", MSSP 13(6); the algorithm as in
// Peeters' thesis, KU Leuven 2000, §3.3):
//   T_{1|i} = [R_i … R_1; R_{i+1} … R_2; …; R_{2i-1} … R_i] = O_i Γ_i,
//   T = U S Vᵀ,  O_n = U_n S_n^½,  C = first block row of O_n,
//   A = O_n↑⁺ O_n↓ (O_n without its last / first block row, least squares),
//   λ = ln(μ)·fs, shapes C·ψ.
// Every order comes from the one SVD. The least squares of all orders also come from one
// factorisation: O_n↑ is the first n columns of O_max↑, and a Householder QR is nested
// (O_max↑ = Q R ⇒ O_n↑ = Q_n R_nn), so A_n = R_nn⁻¹ (Qᵀ O_max↓)_nn, a triangular solve per
// order instead of a QR per order.
#include "core/modal/ssi_cov.h"

#include <cblas.h>
#include <lapacke.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "core/detail/format.h"

namespace modalab::core::modal {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::string str(int v) { return std::to_string(v); }

// Thin SVD by LAPACK's divide and conquer (dgesdd): the fastest LAPACK SVD for the
// square-ish Toeplitz matrices here. Returns U (m × min) and the singular values.
void thin_svd_u(Eigen::MatrixXd a, Eigen::MatrixXd& u, Eigen::VectorXd& s) {
  const lapack_int m = lapack_int(a.rows()), n = lapack_int(a.cols());
  const lapack_int k = std::min(m, n);
  u.resize(m, k);
  s.resize(k);
  Eigen::MatrixXd vt(k, n);
  const lapack_int info =
      LAPACKE_dgesdd(LAPACK_COL_MAJOR, 'S', m, n, a.data(), m, s.data(), u.data(), m, vt.data(), k);
  if (info != 0)
    throw std::runtime_error("ssi-cov: LAPACK dgesdd failed on the " + str(m) + "×" + str(n) +
                             " Toeplitz matrix (info " + std::to_string(info) + ")");
}

// Leading `k` left singular vectors and every singular value from the Gram matrix
// G = T Tᵀ: σ_j = √λ_j(G), U = eigenvectors. One tridiagonalisation (dsytrd) serves both
// the eigenvalues (dsterf, all of them) and the k wanted vectors (dstemr on the
// tridiagonal, then dormtr back to G's basis): the other rows·(rows-k) vectors are never
// formed.
void gram_svd_u(const Eigen::MatrixXd& t, int k, Eigen::MatrixXd& u, Eigen::VectorXd& s) {
  const lapack_int n = lapack_int(t.rows());
  Eigen::MatrixXd g(n, n);
  cblas_dsyrk(CblasColMajor, CblasLower, CblasNoTrans, n, lapack_int(t.cols()), 1.0, t.data(), n,
              0.0, g.data(), n);
  Eigen::VectorXd d(n), e(n), tau(std::max<lapack_int>(n - 1, 1));
  lapack_int info =
      LAPACKE_dsytrd(LAPACK_COL_MAJOR, 'L', n, g.data(), n, d.data(), e.data(), tau.data());
  if (info != 0)
    throw std::runtime_error("ssi-cov: LAPACK dsytrd failed (info " + std::to_string(info) + ")");
  Eigen::VectorXd all = d, e2 = e;
  info = LAPACKE_dsterf(n, all.data(), e2.data());
  if (info != 0)
    throw std::runtime_error("ssi-cov: LAPACK dsterf failed (info " + std::to_string(info) + ")");
  const lapack_int kk = std::min<lapack_int>(k, std::min<lapack_int>(n, lapack_int(t.cols())));
  Eigen::VectorXd w(n);
  Eigen::MatrixXd z(n, kk);
  std::vector<lapack_int> support(2 * size_t(kk));
  lapack_int found = 0, tryrac = 1;
  info = LAPACKE_dstemr(LAPACK_COL_MAJOR, 'V', 'I', n, d.data(), e.data(), 0, 0, n - kk + 1, n,
                        &found, w.data(), z.data(), n, kk, support.data(), &tryrac);
  if (info != 0 || found != kk)
    throw std::runtime_error("ssi-cov: LAPACK dstemr failed (info " + std::to_string(info) + ")");
  info =
      LAPACKE_dormtr(LAPACK_COL_MAJOR, 'L', 'L', 'N', n, kk, g.data(), n, tau.data(), z.data(), n);
  if (info != 0)
    throw std::runtime_error("ssi-cov: LAPACK dormtr failed (info " + std::to_string(info) + ")");
  // Ascending → descending; only min(rows, cols) singular values exist.
  const lapack_int smin = std::min<lapack_int>(n, lapack_int(t.cols()));
  s.resize(smin);
  for (lapack_int j = 0; j < smin; ++j) s(j) = std::sqrt(std::max(0.0, all(n - 1 - j)));
  u.resize(n, kk);
  for (lapack_int j = 0; j < kk; ++j) u.col(j) = z.col(kk - 1 - j);
}

void check_limits(const SsiCovOptions& o, int channels, int references) {
  const int i = o.block_rows;
  // Rank of T ≤ i·r; the shifted least squares needs O↑ ((i-1)·p rows) of full column rank.
  const int limit = std::min(i * references, (i - 1) * channels);
  if (o.max_order > limit)
    throw std::invalid_argument("ssi-cov: max_order " + str(o.max_order) +
                                " exceeds what the data supports: " + str(limit) +
                                " = min(block_rows " + str(i) + " × references " + str(references) +
                                ", (block_rows-1) × channels " + str(channels) +
                                "); raise block_rows or lower max_order");
}

SsiCovResult identify(const OutputCorrelations& corr, double fs, const SsiCovOptions& o) {
  o.validate();
  if (!(fs > 0) || !std::isfinite(fs))
    throw std::invalid_argument("ssi-cov: sample rate must be positive, is " + detail::number(fs) +
                                " Hz");
  const int i = o.block_rows;
  if (int(corr.lags.size()) < 2 * i)
    throw std::invalid_argument("ssi-cov: block_rows " + str(i) + " needs lags 1.." +
                                str(2 * i - 1) + ", the correlations have 0.." +
                                str(int(corr.lags.size()) - 1));
  const int p = int(corr.lags[0].rows()), r = int(corr.lags[0].cols());
  for (const auto& R : corr.lags)
    if (!R.allFinite()) throw std::invalid_argument("ssi-cov: the correlations are not finite");
  check_limits(o, p, r);

  SsiCovResult out;
  out.channels = p;
  out.references = r;
  out.block_rows = i;
  out.samples = corr.samples;
  out.sample_rate_hz = fs;

  auto t0 = Clock::now();
  Eigen::MatrixXd toeplitz(Eigen::Index(p) * i, Eigen::Index(r) * i);
  for (int a = 0; a < i; ++a)
    for (int b = 0; b < i; ++b)
      toeplitz.block(Eigen::Index(a) * p, Eigen::Index(b) * r, p, r) = corr.lags[size_t(i + a - b)];
  out.seconds.toeplitz = seconds_since(t0);

  t0 = Clock::now();
  Eigen::MatrixXd u;
  const double size = double(std::max(p, r) * i), eps = std::numeric_limits<double>::epsilon();
  double relative_floor = size * eps;
  if (o.svd == ToeplitzSvd::kGramEigen) {
    gram_svd_u(toeplitz, o.max_order, u, out.singular_values);
    relative_floor = std::sqrt(size * eps);
  } else {
    thin_svd_u(std::move(toeplitz), u, out.singular_values);
  }
  out.seconds.svd = seconds_since(t0);
  const double s1 = out.singular_values.size() ? out.singular_values(0) : 0;
  const double tiny = s1 * relative_floor;
  out.numerical_rank = int((out.singular_values.array() > tiny).count());
  if (s1 == 0) throw std::invalid_argument("ssi-cov: the correlations are all zero (no response)");

  t0 = Clock::now();
  const int nmax = o.max_order;
  if (nmax > out.numerical_rank)
    out.warnings.push_back(
        "orders above " + str(out.numerical_rank) +
        " exceed the numerical rank of the Toeplitz matrix: their extra poles fit round-off");
  // O = U S^½; singular values at round-off level are floored so the scaling stays finite.
  Eigen::VectorXd sqrt_s =
      out.singular_values.head(nmax).cwiseMax(tiny > 0 ? tiny : 1e-300).cwiseSqrt();
  const Eigen::MatrixXd obs = u.leftCols(nmax) * sqrt_s.asDiagonal();
  const Eigen::Index up_rows = Eigen::Index(p) * (i - 1);
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(obs.topRows(up_rows));
  const Eigen::MatrixXd qt_down =
      (qr.householderQ().adjoint() * obs.bottomRows(up_rows)).topRows(nmax);
  const Eigen::MatrixXd r_full = qr.matrixQR().topRows(nmax).triangularView<Eigen::Upper>();
  for (int n = o.min_order; n <= nmax; n += o.order_step) {
    const Eigen::MatrixXd a_n = r_full.topLeftCorner(n, n).triangularView<Eigen::Upper>().solve(
        qt_down.topLeftCorner(n, n));
    OrderPoles order;
    order.order = n;
    if (a_n.allFinite())
      order.poles = discrete_model_poles(a_n, obs.topLeftCorner(p, n), fs);
    else
      out.warnings.push_back("order " + str(n) + ": singular least squares, no poles");
    out.sweep.push_back(std::move(order));
  }
  out.seconds.orders = seconds_since(t0);
  return out;
}

template <typename Matrix>
SsiCovResult identify_samples(const Matrix& samples, double fs, const SsiCovOptions& o) {
  o.validate();
  const int i = o.block_rows;
  const int refs =
      o.reference_channels.empty() ? int(samples.cols()) : int(o.reference_channels.size());
  check_ssi_cov_data(o, long(samples.rows()), int(samples.cols()),
                     refs);  // before the costly correlations
  CorrelationOptions co;
  co.max_lag = 2 * i - 1;
  co.reference_channels = o.reference_channels;
  co.remove_mean = o.remove_mean;
  co.method = o.correlation_method;
  co.validate(int(samples.cols()), long(samples.rows()));
  const auto t0 = Clock::now();
  const OutputCorrelations corr = output_correlations(samples, co);
  const double t_corr = seconds_since(t0);
  SsiCovResult out = identify(corr, fs, o);
  out.seconds.correlations = t_corr;
  return out;
}

}  // namespace

void SsiCovOptions::validate() const {
  if (block_rows < 2)
    throw std::invalid_argument("ssi-cov: block_rows must be >= 2, is " + str(block_rows));
  if (min_order < 1)
    throw std::invalid_argument("ssi-cov: min_order must be >= 1, is " + str(min_order));
  if (max_order < min_order)
    throw std::invalid_argument("ssi-cov: max_order " + str(max_order) + " is below min_order " +
                                str(min_order));
  if (order_step < 1)
    throw std::invalid_argument("ssi-cov: order_step must be >= 1, is " + str(order_step));
}

void check_ssi_cov_data(const SsiCovOptions& o, long samples, int channels, int references) {
  o.validate();
  const int i = o.block_rows;
  if (samples < 40L * i)
    throw std::invalid_argument(
        "ssi-cov: " + std::to_string(samples) + " samples are too few for block_rows " + str(i) +
        ": need at least " + std::to_string(40L * i) + " (20 × the 2i lags)");
  check_limits(o, channels, references);
}

SsiCovResult ssi_cov(const Eigen::Ref<const Eigen::MatrixXf>& samples, double fs,
                     const SsiCovOptions& o) {
  return identify_samples(samples, fs, o);
}
SsiCovResult ssi_cov(const Eigen::Ref<const Eigen::MatrixXd>& samples, double fs,
                     const SsiCovOptions& o) {
  return identify_samples(samples, fs, o);
}
SsiCovResult ssi_cov(const OutputCorrelations& correlations, double fs, const SsiCovOptions& o) {
  return identify(correlations, fs, o);
}

std::vector<PoleEstimate> discrete_model_poles(const Eigen::MatrixXd& A, const Eigen::MatrixXd& C,
                                               double fs) {
  if (A.rows() != A.cols() || C.cols() != A.rows())
    throw std::invalid_argument("discrete_model_poles: A is " + std::to_string(A.rows()) + "×" +
                                std::to_string(A.cols()) + ", C " + std::to_string(C.rows()) + "×" +
                                std::to_string(C.cols()) +
                                "; need A square and C with A's columns");
  if (!A.allFinite() || !C.allFinite())
    throw std::invalid_argument("discrete_model_poles: A or C is not finite");
  std::vector<PoleEstimate> poles;
  if (A.rows() == 0) return poles;
  Eigen::EigenSolver<Eigen::MatrixXd> eig(A, true);
  if (eig.info() != Eigen::Success) return poles;
  const Eigen::VectorXcd& mu = eig.eigenvalues();
  for (Eigen::Index k = 0; k < mu.size(); ++k) {
    if (!(mu(k).imag() > 0)) continue;
    PoleEstimate pe;
    pe.pole = std::log(mu(k)) * fs;
    const Eigen::VectorXcd shape = C.cast<std::complex<double>>() * eig.eigenvectors().col(k);
    if (shape.squaredNorm() > 0) pe.shape = normalize_shape(shape);
    poles.push_back(std::move(pe));
  }
  std::sort(poles.begin(), poles.end(), [](const PoleEstimate& a, const PoleEstimate& b) {
    return std::abs(a.pole) < std::abs(b.pole);
  });
  return poles;
}

}  // namespace modalab::core::modal
