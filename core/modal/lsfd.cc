// LSFD: linear least squares for residues and residual terms given the poles.
// References: B. Peeters et al., Shock and Vibration 11 (2004), eq. 14-15 (the
// polyreference form with participation factors, lower and upper residuals); N. Maia,
// J. Silva, "Theoretical and Experimental Modal Analysis" (1997), §4.4 (the residue of a
// proportionally damped mode, φ_p φ_q/(2jω_d) for unit modal mass).
#include "core/modal/lsfd.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <numbers>
#include <numeric>
#include <stdexcept>
#include <string>

#include "core/detail/check.h"

namespace modalab::core::modal {
namespace {

using cd = std::complex<double>;

using detail::num;

int type_power(signal::FrfType t) {
  switch (t) {
    case signal::FrfType::kReceptance:
      return 0;
    case signal::FrfType::kMobility:
      return 1;
    case signal::FrfType::kAccelerance:
      return 2;
  }
  return 0;
}

// Rotates l to unit norm with its largest component real positive; returns the factor c
// with l_new = c·l_old.
cd normalise_participation(Eigen::VectorXcd& l) {
  Eigen::Index big = 0;
  l.cwiseAbs().maxCoeff(&big);
  const double norm = l.norm();
  if (norm == 0) return 1.0;
  const cd c = std::conj(l(big)) / (std::abs(l(big)) * norm);
  l *= c;
  return c;
}

}  // namespace

void LsfdOptions::validate() const {
  const bool whole = band_hz[0] == 0 && band_hz[1] == 0;
  MODALAB_REQUIRE(whole || (std::isfinite(band_hz[0]) && std::isfinite(band_hz[1]) &&
                            band_hz[0] >= 0 && band_hz[0] < band_hz[1]),
                  "LsfdOptions.band_hz " + num(band_hz[0]) + "-" + num(band_hz[1]) +
                      " Hz must satisfy 0 <= low < high (or be {0, 0} for the whole grid)");
}

LsfdResult lsfd(const signal::FrfSet& frf, const std::vector<PoleEstimate>& poles_in,
                const LsfdOptions& options) {
  options.validate();
  const Eigen::Index grid = frf.lines();
  const int l = int(frf.outputs.size()), m = int(frf.inputs.size());
  MODALAB_REQUIRE(grid > 0 && l > 0 && m > 0,
                  "LSFD: the FRF set has " + std::to_string(grid) + " lines, " + std::to_string(l) +
                      " outputs and " + std::to_string(m) + " inputs; needs at least one of each");
  MODALAB_REQUIRE(frf.data.rows() == grid && frf.data.cols() == Eigen::Index(l) * m,
                  "LSFD: FRF data is " + std::to_string(frf.data.rows()) + "x" +
                      std::to_string(frf.data.cols()) + "; expected " + std::to_string(grid) + "x" +
                      std::to_string(l * m));
  for (Eigen::Index k = 0; k < grid; ++k)
    MODALAB_REQUIRE(
        std::isfinite(frf.frequency_hz(k)) &&
            (k == 0 || frf.frequency_hz(k) > frf.frequency_hz(k - 1)),
        "LSFD: frequency_hz is not finite and strictly ascending at line " + std::to_string(k));
  const double f0 = frf.frequency_hz(0), f1 = frf.frequency_hz(grid - 1);
  double low = f0, high = f1;
  if (!(options.band_hz[0] == 0 && options.band_hz[1] == 0)) {
    low = options.band_hz[0];
    high = options.band_hz[1];
    const double tol = 1e-9 * std::max(1.0, std::abs(f1));
    MODALAB_REQUIRE(low >= f0 - tol && high <= f1 + tol,
                    "LSFD: band " + num(low) + "-" + num(high) + " Hz is outside the FRF grid " +
                        num(f0) + "-" + num(f1) + " Hz");
  }
  std::vector<Eigen::Index> used;
  for (Eigen::Index k = 0; k < grid; ++k) {
    const double f = frf.frequency_hz(k);
    if (f < low || f > high * (1 + 1e-12)) continue;
    if (options.lower_residual && f <= 0) continue;
    used.push_back(k);
  }
  const int lines = int(used.size());
  for (Eigen::Index c = 0; c < frf.data.cols(); ++c)
    for (Eigen::Index k : used)
      MODALAB_REQUIRE(std::isfinite(frf.data(k, c).real()) && std::isfinite(frf.data(k, c).imag()),
                      "LSFD: FRF data is not finite at line " + std::to_string(k) + " (" +
                          num(frf.frequency_hz(k)) + " Hz), column " + std::to_string(c));

  MODALAB_REQUIRE(!poles_in.empty(), "LSFD: no poles given");
  for (size_t r = 0; r < poles_in.size(); ++r) {
    const cd p = poles_in[r].pole;
    MODALAB_REQUIRE(std::isfinite(p.real()) && std::isfinite(p.imag()) && p.imag() > 0,
                    "LSFD: pole " + std::to_string(r) + " (" + num(p.real()) + " + " +
                        num(p.imag()) + "j rad/s) must be finite with Im > 0");
    for (size_t q = 0; q < r; ++q)
      MODALAB_REQUIRE(
          std::abs(p - poles_in[q].pole) > 1e-12 * std::abs(p),
          "LSFD: poles " + std::to_string(q) + " and " + std::to_string(r) + " coincide");
  }
  // Modes in ascending frequency.
  std::vector<size_t> order(poles_in.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return std::abs(poles_in[a].pole) < std::abs(poles_in[b].pole);
  });
  std::vector<PoleEstimate> poles;
  for (size_t i : order) poles.push_back(poles_in[i]);
  const int nmodes = int(poles.size());

  const bool complex_modes = options.mode_model == LsfdOptions::ModeModel::kComplex;
  bool poly = complex_modes && options.use_participation && m > 1;
  for (const PoleEstimate& p : poles)
    poly = poly && p.participation.size() == m && p.participation.norm() > 0 &&
           p.participation.allFinite();
  const int per_mode = complex_modes ? 2 : 1;
  const int n_res = int(options.lower_residual) + int(options.upper_residual);
  const int unknowns = per_mode * nmodes + n_res * (poly ? m : 1);
  const long equations_lines = poly ? long(lines) * m : long(lines);
  MODALAB_REQUIRE(
      equations_lines >= 2L * unknowns,
      "LSFD: " + std::to_string(lines) + " lines in the band " + num(low) + "-" + num(high) +
          " Hz" + (poly ? " (x " + std::to_string(m) + " references)" : std::string()) + " for " +
          std::to_string(unknowns) + " real unknowns (" + std::to_string(per_mode) + " per mode, " +
          std::to_string(n_res) + " residuals" + (poly ? " per reference" : "") +
          "): needs at least " + std::to_string(2 * unknowns) + " (2 lines per unknown)");

  const int p_pow = type_power(frf.type);
  // Per-line complex basis functions of one mode, in the measured FRF type.
  Eigen::VectorXcd fac(lines), omega(lines);
  for (int t = 0; t < lines; ++t) {
    const double w = 2 * std::numbers::pi * frf.frequency_hz(used[t]);
    omega(t) = w;
    fac(t) = std::pow(cd(0, w), p_pow);
  }
  auto phi = [&](const cd& lambda, int t) { return fac(t) / (cd(0, omega(t).real()) - lambda); };

  const int rows_per_block = 2 * lines;
  const int blocks = poly ? m : 1;
  const int rhs_cols = poly ? l : l * m;
  Eigen::MatrixXd basis = Eigen::MatrixXd::Zero(rows_per_block * blocks, unknowns);
  Eigen::MatrixXd rhs(rows_per_block * blocks, rhs_cols);
  for (int blk = 0; blk < blocks; ++blk) {
    const int row0 = blk * rows_per_block;
    for (int r = 0; r < nmodes; ++r) {
      const cd lam = poles[r].pole;
      const cd li = poly ? poles[r].participation(blk) : cd(1, 0);
      for (int t = 0; t < lines; ++t) {
        const cd a = phi(lam, t), b = phi(std::conj(lam), t);
        if (complex_modes) {
          const cd u = li * a + std::conj(li) * b, v = cd(0, 1) * (li * a - std::conj(li) * b);
          basis(row0 + t, 2 * r) = u.real();
          basis(row0 + lines + t, 2 * r) = u.imag();
          basis(row0 + t, 2 * r + 1) = v.real();
          basis(row0 + lines + t, 2 * r + 1) = v.imag();
        } else {
          // R/((jω-λ)(jω-λ*)) = (R/(2jω_d))·(1/(jω-λ) - 1/(jω-λ*))
          const cd u = (a - b) / cd(0, 2 * lam.imag());
          basis(row0 + t, r) = u.real();
          basis(row0 + lines + t, r) = u.imag();
        }
      }
    }
    int col = per_mode * nmodes + (poly ? blk * n_res : 0);
    for (int t = 0; t < lines; ++t) {
      int cc = col;
      const double w = omega(t).real();
      if (options.lower_residual) {
        const cd u = -fac(t) / (w * w);
        basis(row0 + t, cc) = u.real();
        basis(row0 + lines + t, cc) = u.imag();
        ++cc;
      }
      if (options.upper_residual) {
        basis(row0 + t, cc) = fac(t).real();
        basis(row0 + lines + t, cc) = fac(t).imag();
      }
    }
    for (int c = 0; c < rhs_cols; ++c) {
      const Eigen::Index col_frf = poly ? frf.column(c, blk) : c;
      for (int t = 0; t < lines; ++t) {
        const cd h = frf.data(used[t], col_frf);
        rhs(row0 + t, c) = h.real();
        rhs(row0 + lines + t, c) = h.imag();
      }
    }
  }
  // Column scaling (the residual columns differ from the modal ones by orders of
  // magnitude), one Householder QR, all FRFs as right-hand sides.
  Eigen::VectorXd scale(unknowns);
  for (int j = 0; j < unknowns; ++j) {
    const double nrm = basis.col(j).norm();
    scale(j) = nrm > 0 ? 1 / nrm : 1;
  }
  const Eigen::MatrixXd scaled = basis * scale.asDiagonal();
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(scaled);
  const Eigen::MatrixXd x = scale.asDiagonal() * qr.solve(rhs);
  LsfdResult result;
  {
    const Eigen::MatrixXd rfac = qr.matrixQR().topRows(unknowns).triangularView<Eigen::Upper>();
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(rfac);
    const Eigen::VectorXd& sv = svd.singularValues();
    result.basis_condition =
        sv(sv.size() - 1) > 0 ? sv(0) / sv(sv.size() - 1) : std::numeric_limits<double>::infinity();
  }
  const double rhs_norm = rhs.norm();
  result.error_percent = rhs_norm > 0 ? 100 * (rhs - basis * x).norm() / rhs_norm : 0;
  result.unknowns = unknowns;
  result.lines = lines;
  result.polyreference = poly;

  // Driving points.
  std::vector<std::pair<int, int>> drive;
  for (int o = 0; o < l; ++o)
    for (int i = 0; i < m; ++i)
      if (frf.outputs[o] == frf.inputs[i]) drive.emplace_back(o, i);
  result.driving_points = int(drive.size());

  ModalModel& model = result.model;
  model.method = "lsfd";
  model.dofs = frf.outputs;
  model.references = frf.inputs;
  model.band_hz[0] = low;
  model.band_hz[1] = high;
  for (int r = 0; r < nmodes; ++r) {
    const cd lam = poles[r].pole;
    Eigen::VectorXcd psi(l), part(m);
    if (poly) {
      for (int o = 0; o < l; ++o) psi(o) = cd(x(2 * r, o), x(2 * r + 1, o));
      part = poles[r].participation;
      const cd c = normalise_participation(part);
      psi /= c;
    } else {
      Eigen::MatrixXcd res(l, m);  // receptance-equivalent residue A_r
      for (int o = 0; o < l; ++o)
        for (int i = 0; i < m; ++i) {
          const int c = int(frf.column(o, i));
          res(o, i) =
              complex_modes ? cd(x(2 * r, c), x(2 * r + 1, c)) : x(r, c) / cd(0, 2 * lam.imag());
        }
      if (m == 1) {
        psi = res.col(0);
        part = Eigen::VectorXcd::Ones(1);
      } else {
        Eigen::JacobiSVD<Eigen::MatrixXcd> svd(res, Eigen::ComputeThinU | Eigen::ComputeThinV);
        part = svd.matrixV().col(0).conjugate();
        psi = svd.singularValues()(0) * svd.matrixU().col(0);
        const cd c = normalise_participation(part);
        psi /= c;
      }
    }
    Mode mode;
    mode.pole = lam;
    mode.frequency_hz = natural_frequency_hz(lam);
    mode.damping_ratio = damping_ratio(lam);
    if (!drive.empty()) {
      int best = 0;
      double best_abs = -1;
      for (size_t d = 0; d < drive.size(); ++d) {
        const double v = std::abs(psi(drive[d].first) * part(drive[d].second));
        if (v > best_abs) {
          best_abs = v;
          best = int(d);
        }
      }
      const auto [po, pi] = drive[best];
      const cd two_j_wd(0, 2 * lam.imag());
      const cd root = std::sqrt(two_j_wd * psi(po) * part(pi));
      if (std::abs(root) > 0) {
        const cd k = two_j_wd * part(pi) / root;
        psi *= k;
        part /= k;
        mode.mass_normalised = true;
        mode.modal_mass = 1.0;
      }
    }
    mode.shape = psi;
    mode.participation = part;
    if (psi.norm() > 0) {
      mode.mpc = mpc(psi);
      mode.mpd = mpd(psi);
    }
    model.modes.push_back(std::move(mode));
  }
  if (n_res > 0) {
    Eigen::MatrixXcd lr = Eigen::MatrixXcd::Zero(l, m), ur = Eigen::MatrixXcd::Zero(l, m);
    const int base = per_mode * nmodes;
    for (int o = 0; o < l; ++o)
      for (int i = 0; i < m; ++i) {
        const int xc = poly ? o : int(frf.column(o, i));
        const int xr = base + (poly ? i * n_res : 0);
        int cc = xr;
        if (options.lower_residual) lr(o, i) = x(cc++, xc);
        if (options.upper_residual) ur(o, i) = x(cc, xc);
      }
    if (options.lower_residual) model.lower_residual = lr;
    if (options.upper_residual) model.upper_residual = ur;
  }
  return result;
}

}  // namespace modalab::core::modal
