// Rigid-body modes from mass properties, mass-normalised against the 6 × 6 rigid-body
// mass matrix about the centre of mass (where it is block diagonal).
#include "core/synthesis/rigid_body.h"

#include <cmath>
#include <stdexcept>

namespace modalab::core::synthesis {

void RigidBodyProperties::validate(const std::string& who) const {
  if (!std::isfinite(mass_kg) || mass_kg <= 0)
    throw std::invalid_argument(who + ": rigid_body mass " + std::to_string(mass_kg) +
                                " kg must be > 0");
  if (!center_m.allFinite() || !inertia_kg_m2.allFinite())
    throw std::invalid_argument(who + ": rigid_body center or inertia is not finite");
  const double scale = inertia_kg_m2.cwiseAbs().maxCoeff();
  if ((inertia_kg_m2 - inertia_kg_m2.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale)
    throw std::invalid_argument(who + ": rigid_body inertia is not symmetric");
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(inertia_kg_m2);
  if (!(es.eigenvalues()(0) > 0))
    throw std::invalid_argument(who +
                                ": rigid_body inertia is not positive definite "
                                "(smallest principal moment " +
                                std::to_string(es.eigenvalues()(0)) + " kg·m²)");
  bool any = false;
  for (bool m : motions) any = any || m;
  if (!any) throw std::invalid_argument(who + ": rigid_body selects no rigid motion");
}

Eigen::Matrix<double, 6, 6> RigidBodyProperties::mass_matrix() const {
  Eigen::Matrix<double, 6, 6> m = Eigen::Matrix<double, 6, 6>::Zero();
  m.topLeftCorner<3, 3>() = mass_kg * Eigen::Matrix3d::Identity();
  m.bottomRightCorner<3, 3>() = inertia_kg_m2;
  return m;
}

Eigen::MatrixXd rigid_body_modes(const RigidBodyProperties& body, const std::string& who) {
  body.validate(who);
  int k = 0;
  for (bool m : body.motions) k += m;
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(6, k);
  for (int i = 0, c = 0; i < 6; ++i)
    if (body.motions[i]) S(i, c++) = 1;
  const Eigen::MatrixXd Mk = S.transpose() * body.mass_matrix() * S;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Mk);
  return S * es.eigenvectors() * es.eigenvalues().cwiseSqrt().cwiseInverse().asDiagonal();
}

}  // namespace modalab::core::synthesis
