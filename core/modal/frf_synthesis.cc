// FRF synthesis from a modal model (the LSFD model of lsfd.h, in receptance-equivalent
// residues) and the fit figures: normalised error and the frequency response assurance
// criterion (FRAC, Heylen, Lammens, Sas, "Modal Analysis Theory and Testing", 1997).
#include "core/modal/frf_synthesis.h"

#include <cmath>
#include <complex>
#include <cstdio>
#include <numbers>
#include <stdexcept>
#include <string>

#include "core/detail/check.h"

namespace modalab::core::modal {
namespace {

using cd = std::complex<double>;

using detail::num;

}  // namespace

signal::FrfSet synthesize_frfs(const ModalModel& model, const Eigen::VectorXd& frequency_hz,
                               signal::FrfType type) {
  const Eigen::Index l = Eigen::Index(model.dofs.size()), m = Eigen::Index(model.references.size());
  MODALAB_REQUIRE(l > 0 && m > 0, "synthesize_frfs: the model has " + std::to_string(l) +
                                      " response DOFs and " + std::to_string(m) + " references");
  for (Eigen::Index k = 0; k < frequency_hz.size(); ++k)
    MODALAB_REQUIRE(std::isfinite(frequency_hz(k)) && frequency_hz(k) >= 0,
                    "synthesize_frfs: frequency_hz(" + std::to_string(k) +
                        ") = " + num(frequency_hz(k)) + " must be finite and >= 0");
  for (const Eigen::MatrixXcd* r : {&model.lower_residual, &model.upper_residual})
    MODALAB_REQUIRE(r->size() == 0 || (r->rows() == l && r->cols() == m),
                    "synthesize_frfs: residual matrix is " + std::to_string(r->rows()) + "x" +
                        std::to_string(r->cols()) + "; expected " + std::to_string(l) + "x" +
                        std::to_string(m) + " (dofs x references)");
  // Residue of each mode, flattened in the FrfSet column layout o + l·i.
  std::vector<Eigen::RowVectorXcd> residues;
  for (size_t r = 0; r < model.modes.size(); ++r) {
    const Mode& mode = model.modes[r];
    MODALAB_REQUIRE(mode.shape.size() == l, "synthesize_frfs: mode " + std::to_string(r) +
                                                " shape has " + std::to_string(mode.shape.size()) +
                                                " components for " + std::to_string(l) + " DOFs");
    MODALAB_REQUIRE(
        std::isfinite(mode.pole.real()) && std::isfinite(mode.pole.imag()) && mode.pole.imag() > 0,
        "synthesize_frfs: mode " + std::to_string(r) + " pole must be finite with Im > 0");
    Eigen::VectorXcd part;
    if (mode.participation.size() == m) {
      part = mode.participation;
    } else {
      MODALAB_REQUIRE(mode.participation.size() == 0,
                      "synthesize_frfs: mode " + std::to_string(r) + " participation has " +
                          std::to_string(mode.participation.size()) + " components for " +
                          std::to_string(m) + " references");
      MODALAB_REQUIRE(mode.mass_normalised,
                      "synthesize_frfs: mode " + std::to_string(r) +
                          " has no participation vector and is not mass-normalised");
      part.resize(m);
      for (Eigen::Index i = 0; i < m; ++i) {
        Eigen::Index at = -1;
        for (Eigen::Index o = 0; o < l; ++o)
          if (model.dofs[o] == model.references[i]) at = o;
        MODALAB_REQUIRE(at >= 0, "synthesize_frfs: reference " + std::to_string(i) + " (node " +
                                     std::to_string(model.references[i].node) +
                                     ") is not a response DOF, needed for mode " +
                                     std::to_string(r) + " without participation");
        part(i) = mode.shape(at) / cd(0, 2 * mode.pole.imag());
      }
    }
    Eigen::RowVectorXcd a(l * m);
    for (Eigen::Index i = 0; i < m; ++i)
      for (Eigen::Index o = 0; o < l; ++o) a(o + l * i) = mode.shape(o) * part(i);
    residues.push_back(std::move(a));
  }
  signal::FrfSet out;
  out.frequency_hz = frequency_hz;
  out.outputs = model.dofs;
  out.inputs = model.references;
  out.type = type;
  out.averages = 0;
  const Eigen::Index lines = frequency_hz.size();
  const int p_pow = type == signal::FrfType::kReceptance ? 0
                    : type == signal::FrfType::kMobility ? 1
                                                         : 2;
  Eigen::VectorXcd fac(lines), jw(lines);
  for (Eigen::Index k = 0; k < lines; ++k) {
    jw(k) = cd(0, 2 * std::numbers::pi * frequency_hz(k));
    fac(k) = std::pow(jw(k), p_pow);
  }
  out.data = Eigen::MatrixXcd::Zero(lines, l * m);
  Eigen::VectorXcd a(lines), b(lines);
  for (size_t r = 0; r < residues.size(); ++r) {
    const cd lam = model.modes[r].pole;
    for (Eigen::Index k = 0; k < lines; ++k) {
      a(k) = fac(k) / (jw(k) - lam);
      b(k) = fac(k) / (jw(k) - std::conj(lam));
    }
    out.data.noalias() += a * residues[r];
    out.data.noalias() += b * residues[r].conjugate();
  }
  for (Eigen::Index i = 0; i < m; ++i)
    for (Eigen::Index o = 0; o < l; ++o) {
      const Eigen::Index c = o + l * i;
      for (Eigen::Index k = 0; k < lines; ++k) {
        const double w = jw(k).imag();
        if (model.lower_residual.size() && w > 0)
          out.data(k, c) -= fac(k) * model.lower_residual(o, i) / (w * w);
        if (model.upper_residual.size()) out.data(k, c) += fac(k) * model.upper_residual(o, i);
      }
    }
  return out;
}

FrfFitQuality compare_frfs(const signal::FrfSet& measured, const signal::FrfSet& synthesized,
                           std::array<double, 2> band_hz) {
  const Eigen::Index lines = measured.lines();
  MODALAB_REQUIRE(lines > 0 && synthesized.lines() == lines,
                  "compare_frfs: measured has " + std::to_string(lines) + " lines, synthesized " +
                      std::to_string(synthesized.lines()));
  for (Eigen::Index k = 0; k < lines; ++k)
    MODALAB_REQUIRE(std::abs(measured.frequency_hz(k) - synthesized.frequency_hz(k)) <=
                        1e-9 * std::max(1.0, std::abs(measured.frequency_hz(k))),
                    "compare_frfs: the grids differ at line " + std::to_string(k) + " (" +
                        num(measured.frequency_hz(k)) + " vs " + num(synthesized.frequency_hz(k)) +
                        " Hz)");
  MODALAB_REQUIRE(measured.outputs == synthesized.outputs && measured.inputs == synthesized.inputs,
                  "compare_frfs: the outputs or inputs differ");
  MODALAB_REQUIRE(measured.type == synthesized.type, "compare_frfs: the FRF types differ");
  MODALAB_REQUIRE(
      measured.data.rows() == lines && synthesized.data.rows() == lines &&
          measured.data.cols() == synthesized.data.cols() &&
          measured.data.cols() == Eigen::Index(measured.outputs.size() * measured.inputs.size()),
      "compare_frfs: data shapes differ from lines x outputs*inputs");
  const double f0 = measured.frequency_hz(0), f1 = measured.frequency_hz(lines - 1);
  double low = f0, high = f1;
  if (!(band_hz[0] == 0 && band_hz[1] == 0)) {
    low = band_hz[0];
    high = band_hz[1];
    MODALAB_REQUIRE(
        low < high && low >= f0 - 1e-9 * std::max(1.0, f1) && high <= f1 * (1 + 1e-9) + 1e-12,
        "compare_frfs: band " + num(low) + "-" + num(high) + " Hz is outside the grid " + num(f0) +
            "-" + num(f1) + " Hz");
  }
  Eigen::Index first = 0;
  while (first < lines && measured.frequency_hz(first) < low) ++first;
  Eigen::Index end = first;
  while (end < lines && measured.frequency_hz(end) <= high * (1 + 1e-12)) ++end;
  const Eigen::Index n = end - first;
  MODALAB_REQUIRE(n > 0,
                  "compare_frfs: no lines in the band " + num(low) + "-" + num(high) + " Hz");
  const auto hm = measured.data.middleRows(first, n);
  const auto hs = synthesized.data.middleRows(first, n);
  MODALAB_REQUIRE(hm.allFinite() && hs.allFinite(), "compare_frfs: data not finite in the band");
  FrfFitQuality q;
  q.lines = int(n);
  const Eigen::Index cols = hm.cols();
  q.error_percent.resize(cols);
  q.frac.resize(cols);
  for (Eigen::Index c = 0; c < cols; ++c) {
    const double mm = hm.col(c).squaredNorm(), ss = hs.col(c).squaredNorm();
    MODALAB_REQUIRE(
        mm > 0, "compare_frfs: measured FRF column " + std::to_string(c) + " is zero in the band");
    q.error_percent(c) = 100 * (hm.col(c) - hs.col(c)).norm() / std::sqrt(mm);
    q.frac(c) = ss > 0 ? std::norm(hm.col(c).dot(hs.col(c))) / (mm * ss) : 0;
  }
  q.total_error_percent = 100 * (hm - hs).norm() / hm.norm();
  q.max_error_percent = q.error_percent.maxCoeff();
  q.mean_frac = q.frac.mean();
  q.min_frac = q.frac.minCoeff();
  return q;
}

}  // namespace modalab::core::modal
