// Massless 3-D Euler-Bernoulli frame element (J. S. Przemieniecki, Theory of Matrix
// Structural Analysis, 1968, ch. 5: the 12 × 12 beam stiffness without shear
// deformation) and coincident-point springs, for the joints of journal note 1.
#include "core/synthesis/joint_element.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "core/detail/format.h"

namespace modalab::core::synthesis {
namespace {

void check_stiffness(double v, const char* name) {
  if (!std::isfinite(v) || v < 0)
    throw std::invalid_argument(std::string(name) + " = " + detail::number(v) +
                                " must be finite and >= 0");
}

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

}  // namespace

Matrix12d beam_stiffness_local(double EA, double EIy, double EIz, double GJ, double length) {
  check_stiffness(EA, "EA");
  check_stiffness(EIy, "EIy");
  check_stiffness(EIz, "EIz");
  check_stiffness(GJ, "GJ");
  if (!std::isfinite(length) || length <= 0)
    throw std::invalid_argument("beam length " + detail::number(length) + " m must be > 0");
  const double L = length, L2 = L * L, L3 = L2 * L;
  Matrix12d k = Matrix12d::Zero();
  auto set = [&](int i, int j, double v) { k(i, j) = v, k(j, i) = v; };
  // Axial (u1, u2) and torsion (θx1, θx2).
  set(0, 0, EA / L), set(6, 6, EA / L), set(0, 6, -EA / L);
  set(3, 3, GJ / L), set(9, 9, GJ / L), set(3, 9, -GJ / L);
  // Bending in the x-y plane: v (1, 7), θz (5, 11), θz = dv/dx; stiffness EIz.
  set(1, 1, 12 * EIz / L3), set(7, 7, 12 * EIz / L3), set(1, 7, -12 * EIz / L3);
  set(1, 5, 6 * EIz / L2), set(1, 11, 6 * EIz / L2);
  set(5, 7, -6 * EIz / L2), set(7, 11, -6 * EIz / L2);
  set(5, 5, 4 * EIz / L), set(11, 11, 4 * EIz / L), set(5, 11, 2 * EIz / L);
  // Bending in the x-z plane: w (2, 8), θy (4, 10), θy = -dw/dx; stiffness EIy.
  set(2, 2, 12 * EIy / L3), set(8, 8, 12 * EIy / L3), set(2, 8, -12 * EIy / L3);
  set(2, 4, -6 * EIy / L2), set(2, 10, -6 * EIy / L2);
  set(4, 8, 6 * EIy / L2), set(8, 10, 6 * EIy / L2);
  set(4, 4, 4 * EIy / L), set(10, 10, 4 * EIy / L), set(4, 10, 2 * EIy / L);
  return k;
}

Eigen::Matrix3d beam_frame(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                           const Eigen::Vector3d& y_axis) {
  const Eigen::Vector3d d = b - a;
  if (!d.allFinite() || d.norm() <= 1e-12)
    throw std::invalid_argument("beam end points coincide (use springs)");
  const Eigen::Vector3d x = d.normalized();
  if (!y_axis.allFinite() || y_axis.norm() == 0)
    throw std::invalid_argument("beam y_axis is zero or not finite");
  const Eigen::Vector3d yn = y_axis.normalized();
  const Eigen::Vector3d y_perp = yn - yn.dot(x) * x;  // Gram-Schmidt: y made normal to x
  if (y_perp.norm() < 1e-6)
    throw std::invalid_argument("beam y_axis is parallel to the beam axis a->b");
  const Eigen::Vector3d y = y_perp.normalized();
  Eigen::Matrix3d R;
  R.row(0) = x.transpose();
  R.row(1) = y.transpose();
  R.row(2) = x.cross(y).transpose();
  return R;
}

Matrix12d beam_stiffness_global(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                const BeamProperties& beam) {
  const Eigen::Matrix3d R = beam_frame(a, b, beam.y_axis);
  const Matrix12d kl = beam_stiffness_local(beam.EA, beam.EIy, beam.EIz, beam.GJ, (b - a).norm());
  Matrix12d T = Matrix12d::Zero();
  for (int i = 0; i < 4; ++i) T.block<3, 3>(3 * i, 3 * i) = R;
  Matrix12d kg = T.transpose() * kl * T;
  return 0.5 * (kg + kg.transpose());
}

Matrix12d spring_stiffness(const SpringProperties& springs) {
  static const char* names[6] = {"kx", "ky", "kz", "krx", "kry", "krz"};
  Matrix12d k = Matrix12d::Zero();
  for (int i = 0; i < 6; ++i) {
    check_stiffness(springs.k[i], names[i]);
    k(i, i) = k(i + 6, i + 6) = springs.k[i];
    k(i, i + 6) = k(i + 6, i) = -springs.k[i];
  }
  return k;
}

Eigen::Matrix<double, 6, 6> rigid_transfer(const Eigen::Vector3d& reference,
                                           const Eigen::Vector3d& point) {
  Eigen::Matrix<double, 6, 6> t = Eigen::Matrix<double, 6, 6>::Identity();
  // θ × r = -r × θ = -[r×] θ
  t.block<3, 3>(0, 3) = -skew(point - reference);
  return t;
}

}  // namespace modalab::core::synthesis
