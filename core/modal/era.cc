// Eigensystem realization algorithm: Juang & Pappa, "An eigensystem realization algorithm
// for modal parameter identification and model reduction", J. Guidance 8(5), 1985:
//   H(k) = [Y_{k+a+b}] = O_i A^k Γ_j,  H(0) = U S Vᵀ,
//   A = S_n^{-½} U_nᵀ H(1) V_n S_n^{-½},  C = [I_p 0] U_n S_n^½,  B = S_n^½ V_nᵀ [I_r; 0].
// Every order from the one SVD: A_n is the leading n×n block of the n_max realization.
// Consistency: EMAC and MPC as in Pappa, Elliott & Schenk, "Consistent-mode indicator for
// the eigensystem realization algorithm", J. Guidance 16(5), 1993 — a true mode predicts
// the last block row (column) of the modal observability (controllability) matrix from
// the first one by μ^{i-1} (μ^{j-1}); a noise mode does not.
#include "core/modal/era.h"

#include <lapacke.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include "core/detail/format.h"

namespace modalab::core::modal {
namespace {

std::string str(long v) { return std::to_string(v); }

// One component's EMAC score (1993 paper: magnitude ratio times a phase weight that falls
// linearly to zero at 45°).
double emac_score(std::complex<double> identified, std::complex<double> predicted) {
  const double ai = std::abs(identified), ap = std::abs(predicted);
  if (ai == 0 || ap == 0) return 0;
  const double ratio = std::min(ai / ap, ap / ai);
  const double phase = std::abs(std::arg(identified / predicted));
  return ratio * std::max(0.0, 1.0 - phase / (std::numbers::pi / 4));
}

// Σ |b_l|² score(a_l, b_l) / Σ |b_l|²: weighted by the predicted component.
double emac_vector(const Eigen::VectorXcd& identified, const Eigen::VectorXcd& predicted) {
  double num = 0, den = 0;
  for (Eigen::Index l = 0; l < predicted.size(); ++l) {
    const double w = std::norm(predicted(l));
    num += w * emac_score(identified(l), predicted(l));
    den += w;
  }
  return den > 0 ? num / den : 0;
}

}  // namespace

void EraOptions::validate() const {
  if (block_rows < 0 || block_rows == 1)
    throw std::invalid_argument("era: block_rows must be 0 (automatic) or >= 2, is " +
                                str(block_rows));
  if (block_columns < 0)
    throw std::invalid_argument("era: block_columns must be 0 (automatic) or >= 1, is " +
                                str(block_columns));
  if (first_sample < 0)
    throw std::invalid_argument("era: first_sample must be >= 0, is " + str(first_sample));
  if (min_order < 1)
    throw std::invalid_argument("era: min_order must be >= 1, is " + str(min_order));
  if (max_order < min_order)
    throw std::invalid_argument("era: max_order " + str(max_order) + " is below min_order " +
                                str(min_order));
  if (order_step < 1)
    throw std::invalid_argument("era: order_step must be >= 1, is " + str(order_step));
}

EraResult era(const std::vector<Eigen::MatrixXd>& markov, double fs, const EraOptions& o) {
  o.validate();
  if (!(fs > 0) || !std::isfinite(fs))
    throw std::invalid_argument("era: sample rate must be positive, is " + detail::number(fs) +
                                " Hz");
  if (markov.size() < 2)
    throw std::invalid_argument("era: need at least 2 Markov parameters, have " +
                                str(long(markov.size())));
  const long p = markov[0].rows(), r = markov[0].cols();
  if (p < 1 || r < 1) throw std::invalid_argument("era: Markov parameters are empty");
  for (size_t k = 0; k < markov.size(); ++k) {
    if (markov[k].rows() != p || markov[k].cols() != r)
      throw std::invalid_argument("era: Markov parameter " + str(long(k)) + " is " +
                                  str(markov[k].rows()) + "×" + str(markov[k].cols()) +
                                  ", the first " + str(p) + "×" + str(r));
    if (!markov[k].allFinite())
      throw std::invalid_argument("era: Markov parameter " + str(long(k)) + " is not finite");
  }
  const long nmax = o.max_order;
  // Usable parameters after first_sample: H(0) and H(1) need first + i + j ≤ K + 1... i.e.
  // indices up to first + (i-1) + (j-1) + 1.
  const long available = long(markov.size()) - o.first_sample;  // i + j <= available
  long i = o.block_rows, j = o.block_columns;
  if (i == 0) i = std::max<long>(4, 2 * ((nmax + p - 1) / p) + 2);
  if (j == 0) {
    const long wanted = std::max(i, (nmax + r - 1) / r + 2);
    j = std::min(available - i, std::max(wanted, 2000 / r));
    if (j < wanted) j = wanted;  // reported as too short below
  }
  if (i + j > available)
    throw std::invalid_argument("era: " + str(long(markov.size())) +
                                " Markov parameters are too few for " + str(i) +
                                " block rows and " + str(j) + " block columns from first_sample " +
                                str(o.first_sample) + ": need " + str(o.first_sample + i + j));
  const long limit = std::min(p * i, r * j);
  if (nmax > limit)
    throw std::invalid_argument("era: max_order " + str(nmax) +
                                " exceeds what the data supports: " + str(limit) +
                                " = min(outputs " + str(p) + " × block_rows " + str(i) +
                                ", references " + str(r) + " × block_columns " + str(j) + ")");

  EraResult out;
  out.outputs = int(p);
  out.references = int(r);
  out.block_rows = int(i);
  out.block_columns = int(j);
  out.sample_rate_hz = fs;

  Eigen::MatrixXd h0(p * i, r * j), h1(p * i, r * j);
  for (long a = 0; a < i; ++a)
    for (long b = 0; b < j; ++b) {
      h0.block(a * p, b * r, p, r) = markov[size_t(o.first_sample + a + b)];
      h1.block(a * p, b * r, p, r) = markov[size_t(o.first_sample + a + b + 1)];
    }
  const lapack_int m = lapack_int(h0.rows()), n = lapack_int(h0.cols()), kmin = std::min(m, n);
  Eigen::MatrixXd u(m, kmin), vt(kmin, n);
  out.singular_values.resize(kmin);
  {
    Eigen::MatrixXd work = h0;
    const lapack_int info =
        LAPACKE_dgesdd(LAPACK_COL_MAJOR, 'S', m, n, work.data(), m, out.singular_values.data(),
                       u.data(), m, vt.data(), kmin);
    if (info != 0)
      throw std::runtime_error("era: LAPACK dgesdd failed on the " + str(m) + "×" + str(n) +
                               " Hankel matrix (info " + str(info) + ")");
  }
  const double s1 = out.singular_values(0);
  if (s1 == 0) throw std::invalid_argument("era: the Markov parameters are all zero");
  const double tiny = s1 * double(std::max(m, n)) * std::numeric_limits<double>::epsilon();
  out.numerical_rank = int((out.singular_values.array() > tiny).count());
  if (nmax > out.numerical_rank)
    out.warnings.push_back(
        "orders above " + str(out.numerical_rank) +
        " exceed the numerical rank of the Hankel matrix: their extra poles fit round-off");

  const Eigen::VectorXd sq = out.singular_values.head(nmax).cwiseMax(tiny).cwiseSqrt();
  const Eigen::VectorXd isq = sq.cwiseInverse();
  const Eigen::MatrixXd obs = u.leftCols(nmax) * sq.asDiagonal();   // O_i
  const Eigen::MatrixXd ctrb = sq.asDiagonal() * vt.topRows(nmax);  // Γ_j
  const Eigen::MatrixXd a_max = isq.asDiagonal() *
                                (u.leftCols(nmax).transpose() * h1 * vt.topRows(nmax).transpose()) *
                                isq.asDiagonal();
  using Cd = std::complex<double>;
  for (long nn = o.min_order; nn <= nmax; nn += o.order_step) {
    OrderPoles order;
    order.order = int(nn);
    std::vector<EraPoleQuality> quality;
    Eigen::EigenSolver<Eigen::MatrixXd> eig(a_max.topLeftCorner(nn, nn), true);
    if (eig.info() == Eigen::Success) {
      const Eigen::MatrixXcd psi = eig.eigenvectors();
      Eigen::PartialPivLU<Eigen::MatrixXcd> lu(psi);
      const Eigen::MatrixXcd c_modal = obs.topLeftCorner(p, nn).cast<Cd>() * psi;
      const Eigen::MatrixXcd obs_last = obs.block((i - 1) * p, 0, p, nn).cast<Cd>() * psi;
      const Eigen::MatrixXcd b_modal = lu.solve(ctrb.topLeftCorner(nn, r).cast<Cd>());
      const Eigen::MatrixXcd ctrb_last = lu.solve(ctrb.block(0, (j - 1) * r, nn, r).cast<Cd>());
      const Eigen::VectorXcd& mu = eig.eigenvalues();
      double largest = 0;
      for (Eigen::Index k = 0; k < mu.size(); ++k) {
        if (!(mu(k).imag() > 0)) continue;
        PoleEstimate pe;
        pe.pole = std::log(mu(k)) * fs;
        const Eigen::VectorXcd shape = c_modal.col(k);
        if (shape.squaredNorm() == 0) continue;
        pe.shape = normalize_shape(shape);
        pe.participation = b_modal.row(k).transpose();
        EraPoleQuality q;
        q.emac_output =
            emac_vector(obs_last.col(k), c_modal.col(k) * std::pow(mu(k), double(i - 1)));
        q.emac_input = emac_vector(ctrb_last.row(k).transpose(),
                                   b_modal.row(k).transpose() * std::pow(mu(k), double(j - 1)));
        q.emac = q.emac_output * q.emac_input;
        q.mpc = mpc(shape);
        q.relative_amplitude = shape.norm() * b_modal.row(k).norm();
        largest = std::max(largest, q.relative_amplitude);
        order.poles.push_back(std::move(pe));
        quality.push_back(q);
      }
      for (auto& q : quality)
        q.relative_amplitude = largest > 0 ? q.relative_amplitude / largest : 0;
      // Ascending |λ|, the pole and its quality together.
      std::vector<size_t> idx(order.poles.size());
      for (size_t k = 0; k < idx.size(); ++k) idx[k] = k;
      std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) {
        return std::abs(order.poles[a].pole) < std::abs(order.poles[b].pole);
      });
      OrderPoles sorted;
      sorted.order = order.order;
      std::vector<EraPoleQuality> sorted_quality;
      for (size_t k : idx) {
        sorted.poles.push_back(std::move(order.poles[k]));
        sorted_quality.push_back(quality[k]);
      }
      order = std::move(sorted);
      quality = std::move(sorted_quality);
    } else {
      out.warnings.push_back("order " + str(nn) + ": eigenvalue iteration did not converge");
    }
    out.sweep.push_back(std::move(order));
    out.quality.push_back(std::move(quality));
  }
  return out;
}

std::vector<Eigen::MatrixXd> free_decay_markov(const std::vector<Eigen::MatrixXd>& records) {
  if (records.empty()) throw std::invalid_argument("free_decay_markov: no records");
  const long channels = records[0].cols();
  long length = records[0].rows();
  for (size_t q = 0; q < records.size(); ++q) {
    if (records[q].cols() != channels)
      throw std::invalid_argument("free_decay_markov: record " + str(long(q)) + " has " +
                                  str(records[q].cols()) + " channels, record 0 " + str(channels));
    for (Eigen::Index c = 0; c < records[q].cols(); ++c)
      for (Eigen::Index t = 0; t < records[q].rows(); ++t)
        if (!std::isfinite(records[q](t, c)))
          throw std::invalid_argument("free_decay_markov: record " + str(long(q)) + " channel " +
                                      str(c) + " sample " + str(t) + " is not finite");
    length = std::min<long>(length, records[q].rows());
  }
  std::vector<Eigen::MatrixXd> markov(size_t(length),
                                      Eigen::MatrixXd(channels, long(records.size())));
  for (long k = 0; k < length; ++k)
    for (size_t q = 0; q < records.size(); ++q)
      markov[size_t(k)].col(long(q)) = records[q].row(k).transpose();
  return markov;
}

}  // namespace modalab::core::modal
