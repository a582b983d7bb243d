// pLSCF (PolyMAX). References:
//  [1] B. Peeters, H. Van der Auweraer, P. Guillaume, J. Leuridan, "The PolyMAX
//      frequency-domain method: a new standard for modal parameter estimation?", Shock and
//      Vibration 11 (2004) 395-409: the right matrix-fraction model (eq. 3-5), the reduced
//      normal equations M = 2Σ_o (T_o - S_oᵀR_o⁻¹S_o) (eq. 9-11), the constraint α_n = I
//      (eq. 12), the companion matrix and participation factors (eq. 13).
//  [2] P. Guillaume, P. Verboven, S. Vanlanduit, H. Van der Auweraer, B. Peeters, "A
//      poly-reference implementation of the least-squares complex frequency-domain
//      estimator", IMAC XXI (2003): the Toeplitz structure of R, S, T in the z basis.
//  [3] D. A. Bini, "Numerical computation of polynomial zeros by means of Aberth's method",
//      Numerical Algorithms 13 (1996) 179-200: the root finder for one reference.
#include "core/modal/plscf.h"

#include <lapacke.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdio>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include "core/detail/check.h"

namespace modalab::core::modal {
namespace {

using Clock = std::chrono::steady_clock;
using cd = std::complex<double>;

using detail::seconds_since;

using detail::num;

// Lines [first, first + count) of the grid inside the band.
struct BandLines {
  Eigen::Index first = 0, count = 0;
  double low = 0, high = 0;
};

BandLines select_band(const signal::FrfSet& frf, const double band_hz[2]) {
  const Eigen::Index lines = frf.lines();
  MODALAB_REQUIRE(lines > 0, "pLSCF: the FRF set has no lines");
  MODALAB_REQUIRE(!frf.outputs.empty() && !frf.inputs.empty(),
                  "pLSCF: the FRF set has " + std::to_string(frf.outputs.size()) + " outputs and " +
                      std::to_string(frf.inputs.size()) + " inputs; needs at least one of each");
  const Eigen::Index cols = Eigen::Index(frf.outputs.size() * frf.inputs.size());
  MODALAB_REQUIRE(frf.data.rows() == lines && frf.data.cols() == cols,
                  "pLSCF: FRF data is " + std::to_string(frf.data.rows()) + "x" +
                      std::to_string(frf.data.cols()) + "; expected lines x outputs*inputs = " +
                      std::to_string(lines) + "x" + std::to_string(cols));
  for (Eigen::Index k = 0; k < lines; ++k) {
    MODALAB_REQUIRE(std::isfinite(frf.frequency_hz(k)),
                    "pLSCF: frequency_hz at line " + std::to_string(k) + " is not finite");
    MODALAB_REQUIRE(k == 0 || frf.frequency_hz(k) > frf.frequency_hz(k - 1),
                    "pLSCF: frequency_hz is not strictly ascending at line " + std::to_string(k));
  }
  const double f0 = frf.frequency_hz(0), f1 = frf.frequency_hz(lines - 1);
  BandLines b;
  if (band_hz[0] == 0 && band_hz[1] == 0) {
    b.low = f0;
    b.high = f1;
  } else {
    b.low = band_hz[0];
    b.high = band_hz[1];
    const double tol = 1e-9 * std::max(1.0, std::abs(f1));
    MODALAB_REQUIRE(b.low >= f0 - tol && b.high <= f1 + tol,
                    "pLSCF: band " + num(b.low) + "-" + num(b.high) +
                        " Hz is outside the FRF grid " + num(f0) + "-" + num(f1) + " Hz");
  }
  MODALAB_REQUIRE(b.high > 0, "pLSCF: band upper edge " + num(b.high) + " Hz must be > 0");
  while (b.first < lines && frf.frequency_hz(b.first) < b.low) ++b.first;
  Eigen::Index end = b.first;
  while (end < lines && frf.frequency_hz(end) <= b.high * (1 + 1e-12)) ++end;
  b.count = end - b.first;
  return b;
}

// Roots of the real polynomial Σ_{k=0..n} c_k z^k (c_n != 0) by the Aberth–Ehrlich
// iteration [3]: initial values on circles from the Newton polygon of |c_k|, Jacobi
// updates, arithmetic in split real arrays so the loops over roots vectorise. A root is
// accepted when |p(z)| is below the rounding bound of its Horner evaluation (backward
// error of a few ulps); for |z| > 1 the reversed polynomial is evaluated at 1/z, so nothing
// overflows. Returns false when some root was not accepted within the iteration limit.
bool aberth_roots(const double* c_in, int degree, std::vector<cd>& roots) {
  roots.clear();
  int lo = 0;
  while (lo < degree && c_in[lo] == 0) {  // roots at z = 0 (λ infinite): reported as 0
    roots.emplace_back(0, 0);
    ++lo;
  }
  const double* c = c_in + lo;
  const int n = degree - lo;
  if (n == 0) return true;
  if (n == 1) {
    roots.emplace_back(-c[0] / c[1], 0);
    return true;
  }
  // Upper convex hull of (k, log|c_k|).
  std::vector<int> hull;
  std::vector<double> logc(n + 1, -std::numeric_limits<double>::infinity());
  for (int k = 0; k <= n; ++k) {
    if (c[k] == 0) continue;
    logc[k] = std::log(std::abs(c[k]));
    while (hull.size() >= 2) {
      const int a = hull[hull.size() - 2], b = hull.back();
      // drop b when it lies on or below the segment a-k
      if ((logc[b] - logc[a]) * (k - a) <= (logc[k] - logc[a]) * (b - a))
        hull.pop_back();
      else
        break;
    }
    hull.push_back(k);
  }
  std::vector<double> xr, xi;
  xr.reserve(n);
  xi.reserve(n);
  for (size_t h = 0; h + 1 < hull.size(); ++h) {
    const int ka = hull[h], kb = hull[h + 1], count = kb - ka;
    const double u = std::exp((logc[ka] - logc[kb]) / count);
    for (int j = 0; j < count; ++j) {
      const double angle = 2 * std::numbers::pi * j / count + 2 * std::numbers::pi * ka / n + 0.7;
      xr.push_back(u * std::cos(angle));
      xi.push_back(u * std::sin(angle));
    }
  }
  std::vector<double> ca(n + 1);
  for (int k = 0; k <= n; ++k) ca[k] = std::abs(c[k]);
  const double tol = 6.0 * n * std::numeric_limits<double>::epsilon();

  std::vector<char> done(n, 0);
  std::vector<int> in, out;
  std::vector<double> zr(n), zi(n), pr(n), pi(n), dr(n), di(n), s(n), rr(n), ri(n);
  std::vector<double> nxr(n), nxi(n);
  // One Horner step of the value p, the derivative d and the rounding bound s at the g
  // points z, with coefficient ck (|ck| = ak): both sweeps below run it, over p from the
  // top coefficient inside the unit circle, over the reversed polynomial outside.
  auto horner_step = [&](int g, double ck, double ak) {
    for (int t = 0; t < g; ++t) {
      const double a = zr[t], b = zi[t];
      const double ndr = dr[t] * a - di[t] * b + pr[t];
      const double ndi = dr[t] * b + di[t] * a + pi[t];
      const double npr = pr[t] * a - pi[t] * b + ck;
      const double npi = pr[t] * b + pi[t] * a;
      dr[t] = ndr;
      di[t] = ndi;
      pr[t] = npr;
      pi[t] = npi;
      s[t] = s[t] * std::sqrt(a * a + b * b) + ak;
    }
  };
  constexpr int kMaxIterations = 120;
  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    in.clear();
    out.clear();
    for (int i = 0; i < n; ++i)
      if (!done[i]) (xr[i] * xr[i] + xi[i] * xi[i] <= 1 ? in : out).push_back(i);
    if (in.empty() && out.empty()) break;
    // Newton ratios p/p' for the roots inside the unit circle: Horner on p.
    {
      const int g = int(in.size());
      for (int t = 0; t < g; ++t) {
        zr[t] = xr[in[t]];
        zi[t] = xi[in[t]];
        pr[t] = c[n];
        pi[t] = 0;
        dr[t] = 0;
        di[t] = 0;
        s[t] = ca[n];
      }
      for (int k = n - 1; k >= 0; --k) {
        horner_step(g, c[k], ca[k]);
      }
      for (int t = 0; t < g; ++t) {
        const int i = in[t];
        if (std::sqrt(pr[t] * pr[t] + pi[t] * pi[t]) <= tol * s[t]) {
          done[i] = 1;
          continue;
        }
        const cd ratio = cd(pr[t], pi[t]) / cd(dr[t], di[t]);
        rr[i] = ratio.real();
        ri[i] = ratio.imag();
      }
    }
    // Outside: the reversed polynomial q(w) = Σ c_k w^(n-k) at w = 1/z;
    // p/p' = z q / (n q - w q').
    {
      const int g = int(out.size());
      for (int t = 0; t < g; ++t) {
        const cd w = 1.0 / cd(xr[out[t]], xi[out[t]]);
        zr[t] = w.real();
        zi[t] = w.imag();
        pr[t] = c[0];
        pi[t] = 0;
        dr[t] = 0;
        di[t] = 0;
        s[t] = ca[0];
      }
      for (int k = 1; k <= n; ++k) {
        horner_step(g, c[k], ca[k]);
      }
      for (int t = 0; t < g; ++t) {
        const int i = out[t];
        if (std::sqrt(pr[t] * pr[t] + pi[t] * pi[t]) <= tol * s[t]) {
          done[i] = 1;
          continue;
        }
        const cd q(pr[t], pi[t]), dq(dr[t], di[t]), w(zr[t], zi[t]);
        const cd ratio = cd(xr[i], xi[i]) * q / (double(n) * q - w * dq);
        rr[i] = ratio.real();
        ri[i] = ratio.imag();
      }
    }
    // Aberth corrections (Jacobi: all from the same iterate).
    bool any = false;
    for (int i = 0; i < n; ++i) {
      nxr[i] = xr[i];
      nxi[i] = xi[i];
      if (done[i]) continue;
      any = true;
      double sr = 0, si = 0;
      const double ar = xr[i], ai = xi[i];
      for (int j = 0; j < i; ++j) {
        const double dx = ar - xr[j], dy = ai - xi[j];
        const double inv = 1.0 / (dx * dx + dy * dy);
        sr += dx * inv;
        si -= dy * inv;
      }
      for (int j = i + 1; j < n; ++j) {
        const double dx = ar - xr[j], dy = ai - xi[j];
        const double inv = 1.0 / (dx * dx + dy * dy);
        sr += dx * inv;
        si -= dy * inv;
      }
      const cd ratio(rr[i], ri[i]);
      cd corr = ratio / (1.0 - ratio * cd(sr, si));
      if (!std::isfinite(corr.real()) || !std::isfinite(corr.imag())) corr = ratio;
      nxr[i] = ar - corr.real();
      nxi[i] = ai - corr.imag();
    }
    if (!any) break;
    xr.swap(nxr);
    xi.swap(nxi);
  }
  bool all = true;
  for (int i = 0; i < n; ++i) {
    all = all && done[i];
    roots.emplace_back(xr[i], xi[i]);
  }
  return all;
}

// Eigenvalues of the block companion matrix of A(z) = Σ α_r z^r, α_n = I (m×m blocks):
// x_r = z^r l, z x_r = x_{r+1}, z x_{n-1} = -Σ α_rᵀ x_r, so lᵀA(z) = 0 [1, eq. 13].
bool companion_roots(const Eigen::MatrixXd& alpha_low, int order, int m, std::vector<cd>& roots) {
  const int a = order * m;
  Eigen::MatrixXd comp = Eigen::MatrixXd::Zero(a, a);
  for (int r = 0; r + 1 < order; ++r) comp.block(r * m, (r + 1) * m, m, m).setIdentity();
  for (int r = 0; r < order; ++r)
    comp.block((order - 1) * m, r * m, m, m) = -alpha_low.block(r * m, 0, m, m).transpose();
  std::vector<double> wr(a), wi(a);
  const lapack_int info = LAPACKE_dgeev(LAPACK_COL_MAJOR, 'N', 'N', a, comp.data(), a, wr.data(),
                                        wi.data(), nullptr, 1, nullptr, 1);
  roots.clear();
  if (info != 0) return false;
  for (int i = 0; i < a; ++i) roots.emplace_back(wr[i], wi[i]);
  return true;
}

// Participation factor: left null vector of A(z) (smallest singular vector of A(z)ᵀ),
// evaluated as A(z)/z^n for |z| > 1 so high orders do not overflow.
Eigen::VectorXcd participation_at(const Eigen::MatrixXd& alpha_low, int order, int m, cd z) {
  Eigen::MatrixXcd acc;
  if (std::abs(z) <= 1) {
    acc = Eigen::MatrixXcd::Identity(m, m);
    for (int r = order - 1; r >= 0; --r) acc = acc * z + alpha_low.block(r * m, 0, m, m).cast<cd>();
  } else {
    const cd w = 1.0 / z;
    acc = alpha_low.block(0, 0, m, m).cast<cd>();
    for (int r = 1; r < order; ++r) acc = acc * w + alpha_low.block(r * m, 0, m, m).cast<cd>();
    acc = acc * w + Eigen::MatrixXcd::Identity(m, m);
  }
  Eigen::JacobiSVD<Eigen::MatrixXcd> svd(acc.transpose(), Eigen::ComputeFullV);
  Eigen::VectorXcd l = svd.matrixV().col(m - 1);
  Eigen::Index big = 0;
  l.cwiseAbs().maxCoeff(&big);
  l *= std::conj(l(big)) / std::abs(l(big));
  return l / l.norm();
}

// Minimum-norm solution of the symmetric positive semi-definite system a x = b.
Eigen::MatrixXd minimum_norm_solve(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(a);
  const Eigen::VectorXd& ev = es.eigenvalues();
  const double cut = 1e-12 * std::max(ev.cwiseAbs().maxCoeff(), std::numeric_limits<double>::min());
  Eigen::VectorXd inv(ev.size());
  for (Eigen::Index i = 0; i < ev.size(); ++i) inv(i) = ev(i) > cut ? 1 / ev(i) : 0;
  return es.eigenvectors() * inv.asDiagonal() * (es.eigenvectors().transpose() * b);
}

}  // namespace

void PlscfOptions::validate() const {
  MODALAB_REQUIRE(min_order >= 1,
                  "PlscfOptions.min_order " + std::to_string(min_order) + " must be >= 1");
  MODALAB_REQUIRE(max_order >= min_order, "PlscfOptions.max_order " + std::to_string(max_order) +
                                              " must be >= min_order " + std::to_string(min_order));
  MODALAB_REQUIRE(order_step >= 1,
                  "PlscfOptions.order_step " + std::to_string(order_step) + " must be >= 1");
  const bool whole = band_hz[0] == 0 && band_hz[1] == 0;
  MODALAB_REQUIRE(whole || (std::isfinite(band_hz[0]) && std::isfinite(band_hz[1]) &&
                            band_hz[0] >= 0 && band_hz[0] < band_hz[1]),
                  "PlscfOptions.band_hz " + num(band_hz[0]) + "-" + num(band_hz[1]) +
                      " Hz must satisfy 0 <= low < high (or be {0, 0} for the whole grid)");
  for (Eigen::Index j = 0; j < line_weights.cols(); ++j)
    for (Eigen::Index i = 0; i < line_weights.rows(); ++i)
      MODALAB_REQUIRE(std::isfinite(line_weights(i, j)) && line_weights(i, j) >= 0,
                      "PlscfOptions.line_weights(" + std::to_string(i) + ", " + std::to_string(j) +
                          ") = " + num(line_weights(i, j)) + " must be finite and >= 0");
}

PlscfResult plscf(const signal::FrfSet& frf, const PlscfOptions& options) {
  options.validate();
  const BandLines band = select_band(frf, options.band_hz);
  const int n = options.max_order, np1 = n + 1;
  MODALAB_REQUIRE(band.count >= 2 * np1,
                  "pLSCF: max_order " + std::to_string(n) + " needs at least " +
                      std::to_string(2 * np1) + " lines in the band " + num(band.low) + "-" +
                      num(band.high) + " Hz (2 per numerator coefficient); the band has " +
                      std::to_string(band.count));
  const int l = int(frf.outputs.size()), m = int(frf.inputs.size());
  const Eigen::Index lines = frf.lines();
  const Eigen::MatrixXd& weights = options.line_weights;
  MODALAB_REQUIRE(weights.size() == 0 ||
                      (weights.rows() == lines && (weights.cols() == 1 || weights.cols() == l)),
                  "pLSCF: line_weights is " + std::to_string(weights.rows()) + "x" +
                      std::to_string(weights.cols()) + "; expected " + std::to_string(lines) +
                      "x1 or " + std::to_string(lines) + "x" + std::to_string(l) +
                      " (grid lines x outputs)");
  for (Eigen::Index c = 0; c < frf.data.cols(); ++c)
    for (Eigen::Index k = band.first; k < band.first + band.count; ++k)
      MODALAB_REQUIRE(std::isfinite(frf.data(k, c).real()) && std::isfinite(frf.data(k, c).imag()),
                      "pLSCF: FRF data is not finite at line " + std::to_string(k) + " (" +
                          num(frf.frequency_hz(k)) + " Hz), column " + std::to_string(c) +
                          " (output " + std::to_string(c % l) + ", input " + std::to_string(c / l) +
                          ")");

  PlscfResult result;
  result.sample_time_s = 1.0 / (2.0 * band.high);
  result.band_hz[0] = band.low;
  result.band_hz[1] = band.high;
  result.lines = int(band.count);
  result.outputs = l;
  result.references = m;
  result.numerator_order = n;
  const double dt = result.sample_time_s;

  // --- 1. Weighted Toeplitz sequences over the lines [2]. With Ω_k = z_k = e^{-jθ_k},
  // θ_k = ω_kΔt, every entry of R_o, S_o, T_o is Re Σ_k g_k Ω_k^d for d = j - i:
  //   R_o: g = w², S_o: g = -w² H_ob, T_o(a, b): g = w² conj(H_oa) H_ob,
  // and Re(g e^{-jdθ}) = Re g·cos dθ + Im g·sin dθ. So for d = 0..n we need
  // P(d) = Σ Re g cos dθ and Q(d) = Σ Im g sin dθ: two real GEMMs with the cosine and sine
  // tables, over chunks of lines so the tables stay in cache. T is only ever summed over
  // outputs, so its sequences are summed over outputs before the GEMM.
  auto t0 = Clock::now();
  const bool shared_weights = weights.cols() <= 1;
  const int n_r = shared_weights ? 1 : l, n_s = l * m, n_t = m * (m + 1) / 2;
  auto pair_index = [m](int a, int b) {  // a <= b
    return a * m - a * (a - 1) / 2 + (b - a);
  };
  Eigen::MatrixXd p_seq = Eigen::MatrixXd::Zero(np1, n_r + n_s + n_t);
  Eigen::MatrixXd q_seq = Eigen::MatrixXd::Zero(np1, n_s + n_t);
  {
    constexpr Eigen::Index kChunk = 256;
    Eigen::MatrixXd cos_t(kChunk, np1), sin_t(kChunk, np1);
    Eigen::MatrixXd g_re(kChunk, n_r + n_s + n_t), g_im(kChunk, n_s + n_t);
    Eigen::VectorXd w2(kChunk), c1(kChunk), s1(kChunk);
    for (Eigen::Index k0 = band.first; k0 < band.first + band.count; k0 += kChunk) {
      const Eigen::Index nb = std::min(kChunk, band.first + band.count - k0);
      for (Eigen::Index t = 0; t < nb; ++t) {
        const double theta = 2 * std::numbers::pi * frf.frequency_hz(k0 + t) * dt;
        c1(t) = std::cos(theta);
        s1(t) = std::sin(theta);
        cos_t(t, 0) = 1;
        sin_t(t, 0) = 0;
      }
      // cos/sin of dθ by the angle-addition recurrence, re-seeded every 32 columns so the
      // rounding error stays at a few ulps.
      for (int d = 1; d < np1; ++d) {
        if (d % 32 == 0) {
          for (Eigen::Index t = 0; t < nb; ++t) {
            const double theta = 2 * std::numbers::pi * frf.frequency_hz(k0 + t) * dt * d;
            cos_t(t, d) = std::cos(theta);
            sin_t(t, d) = std::sin(theta);
          }
          continue;
        }
        for (Eigen::Index t = 0; t < nb; ++t) {
          cos_t(t, d) = cos_t(t, d - 1) * c1(t) - sin_t(t, d - 1) * s1(t);
          sin_t(t, d) = sin_t(t, d - 1) * c1(t) + cos_t(t, d - 1) * s1(t);
        }
      }
      g_re.topRows(nb).setZero();
      g_im.topRows(nb).setZero();
      for (int o = 0; o < l; ++o) {
        for (Eigen::Index t = 0; t < nb; ++t) {
          const double w = weights.size() == 0 ? 1.0 : weights(k0 + t, shared_weights ? 0 : o);
          w2(t) = w * w;
        }
        if (shared_weights) {
          if (o == 0) g_re.col(0).head(nb) = w2.head(nb);
        } else {
          g_re.col(o).head(nb) = w2.head(nb);
        }
        for (int b = 0; b < m; ++b) {
          const Eigen::Index c = frf.column(o, b);
          for (Eigen::Index t = 0; t < nb; ++t) {
            const cd h = frf.data(k0 + t, c);
            g_re(t, n_r + c) = -w2(t) * h.real();
            g_im(t, c) = -w2(t) * h.imag();
          }
        }
        for (int a = 0; a < m; ++a)
          for (int b = a; b < m; ++b) {
            const int pidx = pair_index(a, b);
            const Eigen::Index ca = frf.column(o, a), cb = frf.column(o, b);
            for (Eigen::Index t = 0; t < nb; ++t) {
              const cd g = w2(t) * std::conj(frf.data(k0 + t, ca)) * frf.data(k0 + t, cb);
              g_re(t, n_r + n_s + pidx) += g.real();
              g_im(t, n_s + pidx) += g.imag();
            }
          }
      }
      p_seq.noalias() += cos_t.topRows(nb).transpose() * g_re.topRows(nb);
      q_seq.noalias() += sin_t.topRows(nb).transpose() * g_im.topRows(nb);
    }
  }
  result.seconds.sums = seconds_since(t0);

  // --- 2. Reduction [1, eq. 11]: M = Σ_o T_o - Σ_o S_oᵀ R_o⁺ S_o, unknowns ordered
  // (power r, reference b) -> r·m + b so the leading (n'+1)·m block belongs to order n'.
  // R_o⁺ from the eigen decomposition of the Toeplitz R_o: in a sub-band R is numerically
  // rank deficient (numerator polynomials that vanish on the band), and those directions
  // are dropped instead of amplified.
  t0 = Clock::now();
  const int nm = np1 * m;
  auto seq_value = [&](int d, int p_col, int q_col, double q_sign) {
    const int ad = std::abs(d);
    const double sgn = d > 0 ? 1.0 : (d < 0 ? -1.0 : 0.0);
    return p_seq(ad, p_col) + q_sign * sgn * (q_col >= 0 ? q_seq(ad, q_col) : 0.0);
  };
  Eigen::MatrixXd reduced(nm, nm);
  for (int i = 0; i < np1; ++i)
    for (int j = 0; j < np1; ++j)
      for (int a = 0; a < m; ++a)
        for (int b = 0; b < m; ++b) {
          const int pidx = a <= b ? pair_index(a, b) : pair_index(b, a);
          reduced(i * m + a, j * m + b) =
              seq_value(j - i, n_r + n_s + pidx, n_s + pidx, a <= b ? 1.0 : -1.0);
        }
  // R_o⁺ = FᵀF with F = L⁻¹ (Cholesky) when R_o is well conditioned (a band reaching down
  // to ~0 Hz: cond ≈ 1), else F = Λ^{-1/2}Vᵀ over the kept eigenvectors. X_o = F S_o and
  // M -= Σ_o X_oᵀX_o, batched over outputs so the products are large GEMM/SYRK calls.
  Eigen::MatrixXd chol_r, w_factor;
  bool r_is_chol = false;
  double worst_condition = 0;
  int worst_rank = np1;
  auto factor_r = [&](int r_col) {
    Eigen::MatrixXd r(np1, np1);
    for (int i = 0; i < np1; ++i)
      for (int j = 0; j < np1; ++j) r(i, j) = p_seq(std::abs(i - j), r_col);
    MODALAB_REQUIRE(r(0, 0) > 0, "pLSCF: all line weights in the band are zero (output " +
                                     std::to_string(r_col) + ")");
    Eigen::LLT<Eigen::MatrixXd> llt_r(r);
    if (llt_r.info() == Eigen::Success) {
      chol_r = llt_r.matrixL();
      const Eigen::VectorXd piv = chol_r.diagonal();
      const double estimate = std::pow(piv.maxCoeff() / piv.minCoeff(), 2);
      if (chol_r.allFinite() && piv.minCoeff() > 0 && estimate < 1e8) {
        r_is_chol = true;
        worst_condition = std::max(worst_condition, estimate);
        return;
      }
    }
    r_is_chol = false;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(r);
    const Eigen::VectorXd& ev = es.eigenvalues();
    const double top = ev(np1 - 1);
    const double cut = 1e-12 * top;
    int first = 0;
    while (first < np1 && ev(first) <= cut) ++first;
    const int rank = np1 - first;
    worst_rank = std::min(worst_rank, rank);
    worst_condition = std::max(worst_condition,
                               ev(0) > 0 ? top / ev(0) : std::numeric_limits<double>::infinity());
    w_factor = ev.tail(rank).cwiseSqrt().cwiseInverse().asDiagonal() *
               es.eigenvectors().rightCols(rank).transpose();
  };
  const int batch = shared_weights ? 8 : 1;
  Eigen::MatrixXd s_batch(np1, batch * nm), x_batch, y;
  for (int o0 = 0; o0 < l; o0 += batch) {
    const int nb = std::min(batch, l - o0);
    if (!shared_weights || o0 == 0) factor_r(shared_weights ? 0 : o0);
    for (int t = 0; t < nb; ++t)
      for (int i = 0; i < np1; ++i)
        for (int j = 0; j < np1; ++j)
          for (int b = 0; b < m; ++b) {
            const int c = int(frf.column(o0 + t, b));
            s_batch(i, t * nm + j * m + b) = seq_value(j - i, n_r + c, c, 1.0);
          }
    const auto s_used = s_batch.leftCols(nb * nm);
    if (r_is_chol)
      x_batch = chol_r.triangularView<Eigen::Lower>().solve(s_used);
    else
      x_batch.noalias() = w_factor * s_used;
    const Eigen::Index rows = x_batch.rows();
    y.resize(nm, nb * rows);  // [X_o1ᵀ X_o2ᵀ ...]: M -= y yᵀ
    for (int t = 0; t < nb; ++t)
      y.middleCols(t * rows, rows) = x_batch.middleCols(t * nm, nm).transpose();
    reduced.selfadjointView<Eigen::Lower>().rankUpdate(y, -1.0);
  }
  result.numerator_condition = worst_condition;
  result.numerator_rank = worst_rank;
  result.seconds.reduction = seconds_since(t0);

  // --- 3. Denominators of every order [1, eq. 12]: with α_n' = I the order-n' problem is
  // M_aa x = -M_ab on the leading blocks. The Cholesky factor of a leading block is the
  // leading block of the Cholesky factor, and M_ab = L_aa L_baᵀ, so x = -L_aa⁻ᵀ L_baᵀ: one
  // factorisation for all orders, one triangular solve per order.
  t0 = Clock::now();
  std::vector<int> orders;
  for (int o = options.min_order; o <= n; o += options.order_step) orders.push_back(o);
  std::vector<Eigen::MatrixXd> alphas(orders.size());
  Eigen::LLT<Eigen::MatrixXd> llt(reduced);
  bool chol_ok = llt.info() == Eigen::Success;
  Eigen::MatrixXd chol;
  if (chol_ok) {
    chol = llt.matrixL();
    chol_ok = chol.allFinite() && chol.diagonal().minCoeff() > 0;
  }
  if (chol_ok) {
    const Eigen::VectorXd piv = chol.diagonal();
    result.reduced_condition_estimate = std::pow(piv.maxCoeff() / piv.minCoeff(), 2);
  }
  for (size_t q = 0; q < orders.size(); ++q) {
    const int a = orders[q] * m;
    Eigen::MatrixXd x;
    if (chol_ok) {
      x = chol.block(a, 0, m, a).transpose();
      chol.topLeftCorner(a, a).transpose().triangularView<Eigen::Upper>().solveInPlace(x);
      x = -x;
    } else {
      const Eigen::MatrixXd m_aa = reduced.topLeftCorner(a, a).selfadjointView<Eigen::Lower>();
      const Eigen::MatrixXd m_ab = reduced.block(a, 0, m, a).transpose();
      Eigen::LLT<Eigen::MatrixXd> part(m_aa);
      bool ok = part.info() == Eigen::Success;
      if (ok) {
        x = -part.solve(m_ab);
        ok = x.allFinite();
      }
      if (!ok) {
        x = -minimum_norm_solve(m_aa, m_ab);
        result.minimum_norm_orders.push_back(orders[q]);
      }
    }
    alphas[q] = std::move(x);
  }
  result.seconds.denominators = seconds_since(t0);

  // --- 4. Roots, poles λ = -ln(z)/Δt (z = e^{-λΔt} in this basis), participation.
  t0 = Clock::now();
  std::vector<cd> roots;
  Eigen::VectorXd coeffs;
  result.sweep.resize(orders.size());
  for (size_t q = 0; q < orders.size(); ++q) {
    const int order = orders[q];
    const Eigen::MatrixXd& alpha = alphas[q];
    bool ok = false;
    if (m == 1) {
      coeffs.resize(order + 1);
      coeffs.head(order) = alpha.col(0);
      coeffs(order) = 1;
      ok = aberth_roots(coeffs.data(), order, roots);
    }
    if (!ok) {
      ++result.companion_orders;
      companion_roots(alpha, order, m, roots);
    }
    OrderPoles& op = result.sweep[q];
    op.order = order;
    for (const cd& z : roots) {
      if (!std::isfinite(z.real()) || !std::isfinite(z.imag()) || std::abs(z) == 0) continue;
      if (!(z.imag() < -1e-10 * std::abs(z))) continue;  // Im λ > 0, complex roots only
      const cd lambda = -std::log(z) / dt;
      if (!options.keep_unstable && lambda.real() >= 0) continue;
      PoleEstimate pe;
      pe.pole = lambda;
      pe.participation = m == 1 ? Eigen::VectorXcd::Ones(1) : participation_at(alpha, order, m, z);
      op.poles.push_back(std::move(pe));
    }
    std::sort(op.poles.begin(), op.poles.end(), [](const PoleEstimate& x, const PoleEstimate& y) {
      return std::abs(x.pole) < std::abs(y.pole);
    });
  }
  result.seconds.poles = seconds_since(t0);
  return result;
}

std::vector<PoleEstimate> poles_nearest(const PoleSweep& sweep, int order,
                                        const std::vector<double>& frequencies_hz) {
  const OrderPoles* found = nullptr;
  for (const OrderPoles& op : sweep)
    if (op.order == order) found = &op;
  MODALAB_REQUIRE(found != nullptr,
                  "poles_nearest: order " + std::to_string(order) + " is not in the sweep");
  MODALAB_REQUIRE(!found->poles.empty(),
                  "poles_nearest: order " + std::to_string(order) + " has no poles");
  std::vector<PoleEstimate> out;
  for (double f : frequencies_hz) {
    const PoleEstimate* best = &found->poles.front();
    for (const PoleEstimate& p : found->poles)
      if (std::abs(natural_frequency_hz(p.pole) - f) <
          std::abs(natural_frequency_hz(best->pole) - f))
        best = &p;
    out.push_back(*best);
  }
  return out;
}

}  // namespace modalab::core::modal
