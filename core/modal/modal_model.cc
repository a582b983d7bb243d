#include "core/modal/modal_model.h"

#include <numbers>
#include <cmath>
#include <stdexcept>
#include <string>

namespace modalab::core::modal {

std::complex<double> pole_from(double frequency_hz, double zeta) {
  if (!(frequency_hz >= 0) || !(zeta >= 0) || !(zeta < 1))
    throw std::invalid_argument("pole_from: frequency " + std::to_string(frequency_hz) +
                                " Hz and damping ratio " + std::to_string(zeta) +
                                " must satisfy f >= 0, 0 <= zeta < 1");
  const double w = 2 * std::numbers::pi * frequency_hz;
  return {-zeta * w, w * std::sqrt(1 - zeta * zeta)};
}

namespace {
void check_nonzero(const Eigen::VectorXcd& v, const char* what) {
  if (v.size() == 0 || v.squaredNorm() == 0)
    throw std::invalid_argument(std::string(what) + ": the shape vector is empty or zero");
}
}  // namespace

double mac(const Eigen::VectorXcd& a, const Eigen::VectorXcd& b) {
  if (a.size() != b.size())
    throw std::invalid_argument("mac: shapes have " + std::to_string(a.size()) + " and " +
                                std::to_string(b.size()) + " components");
  check_nonzero(a, "mac");
  check_nonzero(b, "mac");
  return std::norm(a.dot(b)) / (a.squaredNorm() * b.squaredNorm());
}

Eigen::MatrixXd mac_matrix(const Eigen::MatrixXcd& a, const Eigen::MatrixXcd& b) {
  if (a.rows() != b.rows())
    throw std::invalid_argument("mac_matrix: shapes have " + std::to_string(a.rows()) + " and " +
                                std::to_string(b.rows()) + " components");
  Eigen::MatrixXd out(a.cols(), b.cols());
  for (Eigen::Index j = 0; j < b.cols(); ++j) check_nonzero(b.col(j), "mac_matrix");
  const Eigen::MatrixXcd cross = a.adjoint() * b;
  for (Eigen::Index i = 0; i < a.cols(); ++i) {
    check_nonzero(a.col(i), "mac_matrix");
    const double na = a.col(i).squaredNorm();
    for (Eigen::Index j = 0; j < b.cols(); ++j)
      out(i, j) = std::norm(cross(i, j)) / (na * b.col(j).squaredNorm());
  }
  return out;
}

Eigen::MatrixXd auto_mac(const Eigen::MatrixXcd& a) { return mac_matrix(a, a); }

double mpc(const Eigen::VectorXcd& shape) {
  check_nonzero(shape, "mpc");
  // Eigenvalues of the 2×2 covariance of (Re, Im) components: MPC = ((λ1-λ2)/(λ1+λ2))².
  const Eigen::VectorXd re = shape.real(), im = shape.imag();
  const double sxx = re.squaredNorm(), syy = im.squaredNorm(), sxy = re.dot(im);
  const double tr = sxx + syy;
  const double disc = std::sqrt((sxx - syy) * (sxx - syy) + 4 * sxy * sxy);
  return (disc / tr) * (disc / tr);
}

double mpd(const Eigen::VectorXcd& shape) {
  check_nonzero(shape, "mpd");
  // Best line through the origin: the principal direction of (Re, Im) weighted by |v|
  // (total least squares), then the magnitude-weighted mean angle to it.
  const Eigen::VectorXd re = shape.real(), im = shape.imag();
  Eigen::Matrix2d s = Eigen::Matrix2d::Zero();
  for (Eigen::Index k = 0; k < shape.size(); ++k) {
    const double w = std::abs(shape(k));
    if (w == 0) continue;
    s(0, 0) += re(k) * re(k) / w;
    s(0, 1) += re(k) * im(k) / w;
    s(1, 1) += im(k) * im(k) / w;
  }
  s(1, 0) = s(0, 1);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(s);
  const Eigen::Vector2d dir = eig.eigenvectors().col(1);
  double num = 0, den = 0;
  for (Eigen::Index k = 0; k < shape.size(); ++k) {
    const double w = std::abs(shape(k));
    if (w == 0) continue;
    const double c = std::abs(re(k) * dir(0) + im(k) * dir(1)) / w;
    num += w * std::acos(std::min(1.0, c));
    den += w;
  }
  return num / den * 180 / std::numbers::pi;
}

Eigen::VectorXcd normalize_shape(const Eigen::VectorXcd& shape) {
  check_nonzero(shape, "normalize_shape");
  Eigen::Index k = 0;
  shape.cwiseAbs().maxCoeff(&k);
  return shape / shape(k);
}

}  // namespace modalab::core::modal
