// LM-FBS (de Klerk, Rixen, Voormeeren 2008) with the modal synthesis's joints.
#include "core/synthesis/fbs.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <stdexcept>

namespace modalab::core::synthesis {

FbsInterface joint_interface(const std::vector<Joint>& joints,
                             const std::vector<std::array<Eigen::Index, 2>>& end_dofs,
                             Eigen::Index dofs) {
  if (end_dofs.size() != joints.size())
    throw std::invalid_argument("joint_interface: " + std::to_string(end_dofs.size()) +
                                " end DOF pairs for " + std::to_string(joints.size()) + " joints");
  std::vector<Eigen::RowVectorXd> rows;
  std::vector<double> flex;
  FbsInterface out;
  for (size_t j = 0; j < joints.size(); ++j) {
    const Joint& jt = joints[j];
    for (Eigen::Index e : end_dofs[j])
      if (e < 0 || e + 6 > dofs)
        throw std::invalid_argument("joint " + jt.name + ": end DOF index " + std::to_string(e) +
                                    " outside 0.." + std::to_string(dofs - 6));
    const Matrix12d K = joint_stiffness(jt);
    const Eigen::Matrix<double, 6, 6> Kbb = K.bottomRightCorner<6, 6>();
    const Eigen::Matrix<double, 6, 6> T = rigid_transfer(jt.a.point, jt.b.point);
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(0.5 *
                                                                        (Kbb + Kbb.transpose()));
    const double kmax = es.eigenvalues().cwiseAbs().maxCoeff();
    for (int k = 0; k < 6; ++k) {
      const double kk = es.eigenvalues()(k);
      if (!(kk > 1e-12 * kmax)) {
        ++out.uncoupled_directions;
        continue;
      }
      const Eigen::Matrix<double, 6, 1> v = es.eigenvectors().col(k);
      Eigen::RowVectorXd row = Eigen::RowVectorXd::Zero(dofs);
      row.segment<6>(end_dofs[j][0]) -= v.transpose() * T;
      row.segment<6>(end_dofs[j][1]) += v.transpose();
      rows.push_back(row);
      flex.push_back(1.0 / kk);
    }
  }
  out.B.resize(static_cast<Eigen::Index>(rows.size()), dofs);
  out.flexibility.resize(static_cast<Eigen::Index>(rows.size()));
  for (size_t i = 0; i < rows.size(); ++i) {
    out.B.row(static_cast<Eigen::Index>(i)) = rows[i];
    out.flexibility(static_cast<Eigen::Index>(i)) = flex[i];
  }
  return out;
}

Eigen::MatrixXcd lm_fbs(const Eigen::MatrixXcd& Y, const FbsInterface& c, double joint_loss_factor,
                        double* condition) {
  if (!(joint_loss_factor >= 0))
    throw std::invalid_argument("lm_fbs: joint_loss_factor must be >= 0");
  if (Y.rows() != Y.cols())
    throw std::invalid_argument("lm_fbs: Y is " + std::to_string(Y.rows()) + " × " +
                                std::to_string(Y.cols()) + ", not square");
  if (c.B.cols() != Y.rows())
    throw std::invalid_argument("lm_fbs: B has " + std::to_string(c.B.cols()) + " columns for " +
                                std::to_string(Y.rows()) + " DOFs");
  if (c.B.rows() == 0) return Y;
  const Eigen::MatrixXcd Bc = c.B.cast<std::complex<double>>();
  const Eigen::MatrixXcd YBt = Y * Bc.transpose();
  Eigen::MatrixXcd S = Bc * YBt;
  S.diagonal() +=
      c.flexibility.cast<std::complex<double>>() / std::complex<double>(1, joint_loss_factor);
  const Eigen::PartialPivLU<Eigen::MatrixXcd> lu(S);
  if (condition) *condition = 1.0 / lu.rcond();
  return Y - YBt * lu.solve(Bc * Y);
}

std::vector<double> frf_peaks(const std::vector<double>& f, const std::vector<double>& v) {
  if (f.size() != v.size())
    throw std::invalid_argument("frf_peaks: " + std::to_string(f.size()) + " frequencies, " +
                                std::to_string(v.size()) + " values");
  for (size_t k = 0; k < f.size(); ++k) {
    if (!(f[k] > 0) || (k > 0 && !(f[k] > f[k - 1])))
      throw std::invalid_argument("frf_peaks: frequencies must be > 0 and ascending (line " +
                                  std::to_string(k + 1) + ")");
    if (!(v[k] > 0))
      throw std::invalid_argument("frf_peaks: value at line " + std::to_string(k + 1) +
                                  " is not > 0");
  }
  std::vector<double> peaks;
  for (size_t k = 1; k + 1 < f.size(); ++k) {
    if (!(v[k] > v[k - 1] && v[k] >= v[k + 1])) continue;
    // Parabola y = a + b x + c x² through (log f, log v) at k-1, k, k+1; vertex -b/2c.
    const double x0 = std::log(f[k - 1]), x1 = std::log(f[k]), x2 = std::log(f[k + 1]);
    const double y0 = std::log(v[k - 1]), y1 = std::log(v[k]), y2 = std::log(v[k + 1]);
    const double d01 = (y1 - y0) / (x1 - x0), d12 = (y2 - y1) / (x2 - x1);
    const double c = (d12 - d01) / (x2 - x0);
    const double b = d01 - c * (x0 + x1);
    const double x = c < 0 ? -b / (2 * c) : x1;
    peaks.push_back(std::exp(std::clamp(x, x0, x2)));
  }
  return peaks;
}

void FbsOptions::validate() const {
  if (frequencies_hz.empty()) throw std::invalid_argument("FbsOptions: frequencies_hz is empty");
  for (size_t k = 0; k < frequencies_hz.size(); ++k)
    if (!(frequencies_hz[k] > 0) || (k > 0 && !(frequencies_hz[k] > frequencies_hz[k - 1])))
      throw std::invalid_argument("FbsOptions: frequencies_hz must be > 0 and ascending (line " +
                                  std::to_string(k + 1) + ")");
  if (!(damping_ratio >= 0 && damping_ratio < 1))
    throw std::invalid_argument("FbsOptions: damping_ratio must be in [0, 1)");
  if (!(joint_loss_factor >= 0))
    throw std::invalid_argument("FbsOptions: joint_loss_factor must be >= 0");
  for (int i : inputs)
    if (i < 0) throw std::invalid_argument("FbsOptions: input " + std::to_string(i) + " is < 0");
}

FbsResult fbs_synthesize(const std::vector<Component>& components, const std::vector<Joint>& joints,
                         const FbsOptions& fbs, const SynthesisOptions& options) {
  fbs.validate();
  const PreparedSynthesis p = prepare_synthesis(components, joints, options);
  FbsResult r;
  r.frequencies_hz = fbs.frequencies_hz;
  r.dofs = p.dofs;
  r.warnings = p.warnings;
  const Eigen::Index n = static_cast<Eigen::Index>(p.dofs.size());
  const Eigen::Index N = p.modal_mass.size();
  const Eigen::Index nJ = 12 * static_cast<Eigen::Index>(joints.size());
  r.inputs = fbs.inputs;
  if (r.inputs.empty())
    for (Eigen::Index i = 0; i < n; ++i) r.inputs.push_back(static_cast<int>(i));
  for (int i : r.inputs)
    if (i >= n)
      throw std::invalid_argument("FbsOptions: input " + std::to_string(i) + " is not one of the " +
                                  std::to_string(n) + " synthesized DOFs");
  const Eigen::Index ni = static_cast<Eigen::Index>(r.inputs.size());
  // Modal maps: outputs, inputs and joint ends (stacked, 12 per joint: [u_a θ_a u_b θ_b]).
  Eigen::MatrixXd PJ(nJ, N), Pi(ni, N);
  for (size_t j = 0; j < joints.size(); ++j)
    PJ.middleRows(12 * static_cast<Eigen::Index>(j), 12) = p.joint_dofs[j];
  for (Eigen::Index i = 0; i < ni; ++i) Pi.row(i) = p.shapes.row(r.inputs[i]);
  const Eigen::MatrixXcd Po = p.shapes.cast<std::complex<double>>();
  const Eigen::MatrixXcd Pic = Pi.cast<std::complex<double>>();
  Eigen::MatrixXd RJ = Eigen::MatrixXd::Zero(nJ, nJ);
  r.residual_flexibility_applied = options.use_residual_flexibility && p.joint_residual.size() > 0;
  if (r.residual_flexibility_applied) RJ = p.joint_residual;
  // The interface on the joint-end block alone (the only DOFs B touches).
  std::vector<std::array<Eigen::Index, 2>> ends;
  for (size_t j = 0; j < joints.size(); ++j)
    ends.push_back({12 * static_cast<Eigen::Index>(j), 12 * static_cast<Eigen::Index>(j) + 6});
  const FbsInterface itf = joint_interface(joints, ends, nJ);
  r.uncoupled_directions = itf.uncoupled_directions;
  // Y_c,oi = Y_oi − Y_oJ Bᵀ (B Y_JJ Bᵀ + Γ)⁻¹ B Y_Ji with Y = P diag(h) Pᵀ (+ R on the
  // joint block only): B P_J and B R Bᵀ once, then per line only products with diag(h).
  const Eigen::MatrixXd BP = itf.B * PJ;  // constraints × coordinates
  const Eigen::MatrixXcd BPc = BP.cast<std::complex<double>>();
  const Eigen::MatrixXcd BRB = (itf.B * RJ * itf.B.transpose()).cast<std::complex<double>>();
  Eigen::MatrixXcd right(N, BP.rows() + ni);  // [ (B P_J)ᵀ  P_iᵀ ]
  right << BPc.transpose(), Pic.transpose();
  const std::complex<double> joint_factor(1, fbs.joint_loss_factor);
  std::vector<double> indicator;
  for (double f : fbs.frequencies_hz) {
    const double w = 2 * std::numbers::pi * f;
    Eigen::VectorXcd h(N);
    for (Eigen::Index k = 0; k < N; ++k) {
      const double m = p.modal_mass(k), kk = p.modal_stiffness(k);
      const double wk = kk > 0 ? std::sqrt(kk / m) : 0.0;
      h(k) = 1.0 / std::complex<double>(kk - w * w * m, 2 * fbs.damping_ratio * w * wk * m);
    }
    const Eigen::MatrixXcd hright = h.asDiagonal() * right;
    const Eigen::MatrixXcd out = Po * hright;  // [Y_oJ Bᵀ | Y_oi]
    if (BP.rows() == 0) {                      // nothing coupled
      indicator.push_back(std::max(out.squaredNorm(), 1e-300));
      r.receptance.push_back(out);
      continue;
    }
    const Eigen::MatrixXcd left = BPc * hright;  // [B Y_JJ Bᵀ (modal part) | B Y_Ji]
    Eigen::MatrixXcd S = left.leftCols(BP.rows()) + BRB;
    S.diagonal() += itf.flexibility.cast<std::complex<double>>() / joint_factor;
    const Eigen::PartialPivLU<Eigen::MatrixXcd> lu(S);
    r.max_condition = std::max(r.max_condition, 1.0 / lu.rcond());
    Eigen::MatrixXcd Yc =
        out.rightCols(ni) - out.leftCols(BP.rows()) * lu.solve(left.rightCols(ni));
    indicator.push_back(std::max(Yc.squaredNorm(), 1e-300));
    r.receptance.push_back(std::move(Yc));
  }
  r.peaks_hz = frf_peaks(fbs.frequencies_hz, indicator);
  return r;
}

}  // namespace modalab::core::synthesis
