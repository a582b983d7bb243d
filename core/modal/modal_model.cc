#include "core/modal/modal_model.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numbers>
#include <stdexcept>
#include <string>

#include "core/detail/format.h"
#include "core/io/json_matrix.h"

namespace modalab::core::modal {

std::complex<double> pole_from(double frequency_hz, double zeta) {
  if (!(frequency_hz >= 0) || !(zeta >= 0) || !(zeta < 1))
    throw std::invalid_argument("pole_from: frequency " + detail::number(frequency_hz) +
                                " Hz and damping ratio " + detail::number(zeta) +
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

ModalModel modal_model_from_json(const nlohmann::json& result, const std::string& where) {
  const nlohmann::json& modes = io::json_member(result, "modes", where);
  if (!modes.is_array() || modes.empty())
    throw std::invalid_argument(where + ": 'modes' must be a non-empty array");
  ModalModel m;
  m.method = result.is_object() && result.contains("method") && result["method"].is_string()
                 ? result["method"].get<std::string>()
                 : "json";
  for (size_t r = 0; r < modes.size(); ++r) {
    const std::string at = where + ": modes[" + std::to_string(r) + "]";
    const nlohmann::json& jm = modes[r];
    Mode mode;
    mode.frequency_hz = io::json_number(jm, "frequency_hz", at);
    mode.damping_ratio = io::json_number(jm, "damping_ratio", at);
    if (jm.contains("pole") && jm["pole"].is_object())
      mode.pole = {io::json_number(jm["pole"], "re", at + " pole"),
                   io::json_number(jm["pole"], "im", at + " pole")};
    else
      mode.pole = pole_from(mode.frequency_hz, std::clamp(mode.damping_ratio, 0.0, 0.999999));
    if (jm.contains("mass_normalised")) {
      if (!jm["mass_normalised"].is_boolean())
        throw std::invalid_argument(at + ": 'mass_normalised' is not true/false");
      mode.mass_normalised = jm["mass_normalised"].get<bool>();
    }
    if (jm.contains("modal_mass") && !jm["modal_mass"].is_null()) {
      mode.modal_mass = io::json_number(jm, "modal_mass", at);
      if (!(*mode.modal_mass > 0) || !std::isfinite(*mode.modal_mass))
        throw std::invalid_argument(at + ": modal_mass " + detail::number(*mode.modal_mass) +
                                    " kg is not positive");
    }
    const nlohmann::json& shape = io::json_member(jm, "shape", at);
    if (!shape.is_array() || shape.empty())
      throw std::invalid_argument(at + ": 'shape' must be a non-empty array");
    if (r > 0 && shape.size() != m.dofs.size())
      throw std::invalid_argument(at + ": shape has " + std::to_string(shape.size()) +
                                  " DOFs, modes[0] " + std::to_string(m.dofs.size()));
    mode.shape.resize(Eigen::Index(shape.size()));
    for (size_t k = 0; k < shape.size(); ++k) {
      const std::string sk = at + " shape[" + std::to_string(k) + "]";
      const Dof d = data::dof_from_json(shape[k], sk);
      if (r == 0)
        m.dofs.push_back(d);
      else if (!(m.dofs[k] == d))
        throw std::invalid_argument(sk + ": DOF " + data::dof_string(d) +
                                    " differs from modes[0]'s " + data::dof_string(m.dofs[k]));
      mode.shape(Eigen::Index(k)) = {io::json_number(shape[k], "re", sk),
                                     io::json_number(shape[k], "im", sk)};
    }
    m.modes.push_back(std::move(mode));
  }
  return m;
}

nlohmann::json modal_model_to_json(const ModalModel& model) {
  nlohmann::json modes = nlohmann::json::array();
  for (const Mode& m : model.modes) {
    nlohmann::json shape = nlohmann::json::array();
    for (Eigen::Index k = 0; k < m.shape.size() && size_t(k) < model.dofs.size(); ++k) {
      nlohmann::json e = data::dof_to_json(model.dofs[size_t(k)]);
      e["re"] = m.shape(k).real();
      e["im"] = m.shape(k).imag();
      shape.push_back(e);
    }
    nlohmann::json jm{{"frequency_hz", m.frequency_hz},
                      {"damping_ratio", m.damping_ratio},
                      {"pole", {{"re", m.pole.real()}, {"im", m.pole.imag()}}},
                      {"mass_normalised", m.mass_normalised},
                      {"shape", shape}};
    if (m.modal_mass) jm["modal_mass"] = *m.modal_mass;
    modes.push_back(jm);
  }
  return {{"method", model.method}, {"modes", modes}};
}

}  // namespace modalab::core::modal
