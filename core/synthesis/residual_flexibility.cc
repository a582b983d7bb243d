// Residual flexibility: checks, and the estimate from an FRF fit's upper residuals.
#include "core/synthesis/residual_flexibility.h"

#include <cmath>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "core/synthesis/message_format.h"
#include "core/synthesis/surface_fit.h"

namespace modalab::core::synthesis {
namespace {

using internal::fmt;

}  // namespace

void validate_residual_flexibility(const ResidualFlexibility& r, const std::string& who) {
  const std::string what = who + ": residual_flexibility";
  if (r.points.empty()) throw std::invalid_argument(what + " has no points");
  for (size_t i = 0; i < r.points.size(); ++i) {
    if (!r.points[i].allFinite())
      throw std::invalid_argument(what + ": point " + std::to_string(i + 1) + " is not finite");
    for (size_t k = 0; k < i; ++k)
      if ((r.points[i] - r.points[k]).norm() <= 1e-6)
        throw std::invalid_argument(what + ": points " + std::to_string(k + 1) + " and " +
                                    std::to_string(i + 1) + " coincide " + fmt(r.points[i]));
  }
  const Eigen::Index n = 6 * static_cast<Eigen::Index>(r.points.size());
  if (r.matrix.rows() != n || r.matrix.cols() != n)
    throw std::invalid_argument(what + ": matrix is " + std::to_string(r.matrix.rows()) + " × " +
                                std::to_string(r.matrix.cols()) + ", " + std::to_string(n) + " × " +
                                std::to_string(n) + " expected (6 DOFs per point, " +
                                std::to_string(r.points.size()) + " points)");
  if (!r.matrix.allFinite()) throw std::invalid_argument(what + ": matrix is not finite");
  const double scale = r.matrix.cwiseAbs().maxCoeff();
  const double asym = (r.matrix - r.matrix.transpose()).cwiseAbs().maxCoeff();
  if (asym > 1e-9 * scale)
    throw std::invalid_argument(what + ": matrix is not symmetric (largest |R - Rᵀ| " +
                                fmt(asym, 3) + ", largest |R| " + fmt(scale, 3) + ")");
  if (scale == 0) return;
  // Rotations and translations differ in units; an eigenvalue test on the raw matrix
  // would judge the small block by the large one. Scale by the diagonal first.
  Eigen::VectorXd d = r.matrix.diagonal().cwiseMax(0).cwiseSqrt();
  for (Eigen::Index i = 0; i < n; ++i) d(i) = d(i) > 0 ? 1 / d(i) : 0;
  const Eigen::MatrixXd scaled = d.asDiagonal() * r.matrix * d.asDiagonal();
  // A negative diagonal is not PSD whatever the scaling.
  Eigen::Index worst = 0;
  const double min_diag = r.matrix.diagonal().minCoeff(&worst);
  if (min_diag < -1e-9 * scale)
    throw std::invalid_argument(what + ": matrix is not positive semi-definite (diagonal " +
                                std::to_string(worst + 1) + " is " + fmt(min_diag, 3) + ")");
  // Zero-diagonal rows must be zero (off-diagonals of an unknown DOF).
  for (Eigen::Index i = 0; i < n; ++i)
    if (d(i) == 0 && r.matrix.row(i).cwiseAbs().maxCoeff() > 1e-9 * scale)
      throw std::invalid_argument(what + ": matrix is not positive semi-definite (row " +
                                  std::to_string(i + 1) +
                                  " has a zero diagonal but non-zero off-diagonal values)");
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (scaled + scaled.transpose()),
                                                          Eigen::EigenvaluesOnly);
  const double lo = es.eigenvalues().minCoeff(), hi = es.eigenvalues().cwiseAbs().maxCoeff();
  if (lo < -1e-9 * hi)
    throw std::invalid_argument(what + ": matrix is not positive semi-definite (eigenvalue " +
                                fmt(lo, 3) + " of the diagonally scaled matrix, largest " +
                                fmt(hi, 3) + ")");
}

void UpperResidualOptions::validate() const {
  if (!(max_node_distance_m > 0))
    throw std::invalid_argument("UpperResidualOptions: max_node_distance_m must be > 0");
  if (polynomial_order < 1 || polynomial_order > 6)
    throw std::invalid_argument("UpperResidualOptions: polynomial_order must be 1..6");
}

ResidualFlexibility residual_flexibility_from_upper_residual(
    const std::map<int, Eigen::Vector3d>& nodes, const modal::ModalModel& fit,
    const std::vector<Eigen::Vector3d>& points, const UpperResidualOptions& options,
    const std::string& who, std::vector<std::string>* warnings) {
  options.validate();
  const std::string what = who + ": upper residual";
  if (fit.upper_residual.size() == 0)
    throw std::invalid_argument(what +
                                ": the modes carry no upper residual (an FRF fit "
                                "with upper residuals is needed)");
  if (fit.upper_residual.rows() != static_cast<Eigen::Index>(fit.dofs.size()) ||
      fit.upper_residual.cols() != static_cast<Eigen::Index>(fit.references.size()))
    throw std::invalid_argument(what + " is " + std::to_string(fit.upper_residual.rows()) + " × " +
                                std::to_string(fit.upper_residual.cols()) + " for " +
                                std::to_string(fit.dofs.size()) + " responses × " +
                                std::to_string(fit.references.size()) + " references");
  if (points.empty()) throw std::invalid_argument(what + ": no points asked for");
  // Measured translational responses along the first translational axis found.
  int axis = 0;
  std::vector<int> rows;
  std::vector<double> sign;
  std::vector<Eigen::Vector3d> xyz;
  for (size_t i = 0; i < fit.dofs.size(); ++i) {
    const int a = std::abs(fit.dofs[i].direction);
    if (a < 1 || a > 3) continue;
    if (axis == 0) axis = a;
    if (a != axis) continue;
    const auto it = nodes.find(fit.dofs[i].node);
    if (it == nodes.end()) continue;
    rows.push_back(static_cast<int>(i));
    sign.push_back(fit.dofs[i].direction < 0 ? -1.0 : 1.0);
    xyz.push_back(it->second);
  }
  if (rows.empty())
    throw std::invalid_argument(what +
                                ": no translational response DOF with a node in the geometry");
  const Eigen::Vector3d n_axis = Eigen::Vector3d::Unit(axis - 1);
  const int n = static_cast<int>(rows.size());
  // The reference column of each measured response DOF (-1: not a reference) and its sign.
  std::vector<int> ref(n, -1);
  std::vector<double> ref_sign(n, 1.0);
  for (int i = 0; i < n; ++i)
    for (size_t r = 0; r < fit.references.size(); ++r) {
      const modal::Dof& d = fit.references[r];
      if (d.node == fit.dofs[rows[i]].node && std::abs(d.direction) == axis) {
        ref[i] = static_cast<int>(r);
        ref_sign[i] = d.direction < 0 ? -1.0 : 1.0;
      }
    }
  // U(i, j): residual along +axis at response i per unit force along +axis at node j.
  auto U = [&](int i, int j) -> std::optional<double> {
    if (ref[j] < 0) return std::nullopt;
    return sign[i] * ref_sign[j] * fit.upper_residual(rows[i], ref[j]).real();
  };

  ResidualFlexibility out;
  out.points = points;
  const Eigen::Index p = static_cast<Eigen::Index>(points.size());
  out.matrix = Eigen::MatrixXd::Zero(6 * p, 6 * p);
  if (!options.rotations_from_surface) {
    out.source = "upper residual (translations at driving points)";
    std::vector<int> node_of(static_cast<size_t>(p), -1);
    for (Eigen::Index k = 0; k < p; ++k) {
      double best = options.max_node_distance_m;
      for (int i = 0; i < n; ++i) {
        const double dist = (xyz[i] - points[k]).norm();
        if (ref[i] >= 0 && dist <= best) best = dist, node_of[k] = i;
      }
      if (node_of[k] < 0)
        throw std::invalid_argument(what +
                                    ": no driving point (response and reference along the "
                                    "measured axis) within " +
                                    fmt(options.max_node_distance_m) + " m of point " +
                                    fmt(points[k]));
    }
    int missing = 0;
    Eigen::MatrixXd w(p, p);
    for (Eigen::Index a = 0; a < p; ++a)
      for (Eigen::Index b = 0; b < p; ++b) {
        const auto ab = U(node_of[a], node_of[b]), ba = U(node_of[b], node_of[a]);
        if (ab && ba)
          w(a, b) = 0.5 * (*ab + *ba);
        else if (ab)
          w(a, b) = *ab;
        else if (ba)
          w(a, b) = *ba;
        else
          w(a, b) = 0, ++missing;
      }
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(w, Eigen::EigenvaluesOnly);
    if (es.eigenvalues().minCoeff() < -1e-9 * es.eigenvalues().cwiseAbs().maxCoeff()) {
      const Eigen::VectorXd diag = w.diagonal();
      w = diag.asDiagonal();
      if (warnings)
        warnings->push_back(what +
                            ": the cross terms between joint points do not form a positive "
                            "semi-definite matrix (noise?); only driving-point values are used");
    } else if (missing > 0 && warnings) {
      warnings->push_back(what + ": " + std::to_string(missing / 2) +
                          " cross terms between joint points are not measured and taken as 0");
    }
    for (Eigen::Index a = 0; a < p; ++a)
      for (Eigen::Index b = 0; b < p; ++b)
        out.matrix.block<3, 3>(6 * a, 6 * b) = w(a, b) * n_axis * n_axis.transpose();
    if ((w.diagonal().array() < 0).any())
      throw std::invalid_argument(what + ": a driving-point upper residual is negative");
    return out;
  }

  out.source = "upper residual (surface in both indices)";
  Eigen::MatrixXd Usq(n, n);
  for (int i = 0; i < n; ++i) {
    if (ref[i] < 0)
      throw std::invalid_argument(what +
                                  ": rotations from the surface need the residual at every "
                                  "measured DOF as a reference; node " +
                                  std::to_string(fit.dofs[rows[i]].node) + " is not one");
    for (int j = 0; j < n; ++j) Usq(i, j) = *U(i, j);
  }
  Usq = 0.5 * (Usq + Usq.transpose());
  MeasurementPlane plane;
  SurfaceFit surface;
  try {
    plane = measurement_plane(xyz, n_axis);
    std::vector<Eigen::Vector2d> local;
    for (const auto& q : xyz) local.push_back(plane.local(q));
    SurfaceFitOptions fo;
    fo.max_order = options.polynomial_order;
    surface = fit_surface(local, fo);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(what + ": " + e.what());
  }
  Eigen::MatrixXd A(6 * p, n);  // global [u; θ] at each point from values at the nodes
  for (Eigen::Index k = 0; k < p; ++k) {
    const Eigen::Matrix<double, 3, Eigen::Dynamic> E =
        surface.evaluation_operator(plane.local(points[k]));
    const double h = plane.height(points[k]);
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d theta = plane.e1 * E(2, i) - plane.e2 * E(1, i);
      A.block<3, 1>(6 * k, i) = E(0, i) * plane.normal + theta.cross(h * plane.normal);
      A.block<3, 1>(6 * k + 3, i) = theta;
    }
  }
  out.matrix = A * Usq * A.transpose();
  out.matrix = 0.5 * (out.matrix + out.matrix.transpose());
  return out;
}

}  // namespace modalab::core::synthesis
