// Polynomial surface fits of measured lateral modes, journal note 1 Eq. 4: complete
// polynomials up to the fourth order, least squares, differentiated for the rotations
// that enlarge Φ (Eq. 3).
#include "core/synthesis/surface_fit.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace modalab::core::synthesis {

Eigen::Vector2d MeasurementPlane::local(const Eigen::Vector3d& point) const {
  const Eigen::Vector3d d = point - origin;
  return {d.dot(e1), d.dot(e2)};
}

double MeasurementPlane::height(const Eigen::Vector3d& point) const {
  return (point - origin).dot(normal);
}

MeasurementPlane measurement_plane(const std::vector<Eigen::Vector3d>& points,
                                   const Eigen::Vector3d& measured_direction) {
  if (points.size() < 3)
    throw std::invalid_argument("a measurement plane needs at least 3 points, got " +
                                std::to_string(points.size()));
  if (!measured_direction.allFinite() || measured_direction.norm() == 0)
    throw std::invalid_argument("the measured direction is zero or not finite");
  MeasurementPlane plane;
  plane.normal = measured_direction.normalized();
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : points) c += p;
  c /= static_cast<double>(points.size());
  plane.origin = c;
  Eigen::MatrixXd centred(points.size(), 3);
  for (size_t i = 0; i < points.size(); ++i) centred.row(i) = (points[i] - c).transpose();

  // Best-fit plane of the nodes (for the tilt and flatness report).
  Eigen::JacobiSVD<Eigen::MatrixXd> svd3(centred, Eigen::ComputeThinV);
  const Eigen::Vector3d best_normal = svd3.matrixV().col(2);
  plane.tilt_deg =
      std::acos(std::min(1.0, std::abs(best_normal.dot(plane.normal)))) * 180.0 / std::numbers::pi;
  plane.flatness_rms_m = svd3.singularValues()(2) / std::sqrt(double(points.size()));

  // In-plane principal axes of the points projected on the plane normal to the measurement.
  const Eigen::Matrix3d projector =
      Eigen::Matrix3d::Identity() - plane.normal * plane.normal.transpose();
  const Eigen::MatrixXd projected = centred * projector;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(projected, Eigen::ComputeThinV);
  const Eigen::Vector3d s = svd.singularValues();
  if (s(1) <= 1e-9 * std::max(s(0), 1e-300))
    throw std::invalid_argument(
        "the measuring points are collinear in the plane normal to the measured direction");
  Eigen::Vector3d e1 = svd.matrixV().col(0);
  // Deterministic sense: e1 points along the global axis it is closest to, positively.
  Eigen::Index k;
  e1.cwiseAbs().maxCoeff(&k);
  if (e1(k) < 0) e1 = -e1;
  plane.e1 = (projector * e1).normalized();
  plane.e2 = plane.normal.cross(plane.e1).normalized();
  return plane;
}

void SurfaceFitOptions::validate() const {
  if (max_order < 1 || max_order > 6)
    throw std::invalid_argument("SurfaceFitOptions: max_order " + std::to_string(max_order) +
                                " is not 1..6");
  if (!(min_reciprocal_condition > 0) || !(warn_condition_number > 0) ||
      !(warn_relative_residual > 0))
    throw std::invalid_argument("SurfaceFitOptions: thresholds must be > 0");
}

std::vector<std::pair<int, int>> polynomial_terms(int order) {
  std::vector<std::pair<int, int>> t;
  for (int d = 0; d <= order; ++d)
    for (int py = 0; py <= d; ++py) t.emplace_back(d - py, py);
  return t;
}

namespace {

Eigen::MatrixXd design_matrix(const std::vector<Eigen::Vector2d>& xi,
                              const std::vector<std::pair<int, int>>& terms) {
  Eigen::MatrixXd V(xi.size(), terms.size());
  for (size_t i = 0; i < xi.size(); ++i)
    for (size_t j = 0; j < terms.size(); ++j)
      V(i, j) = std::pow(xi[i](0), terms[j].first) * std::pow(xi[i](1), terms[j].second);
  return V;
}

// d/dξ of ξ^p: p ξ^(p-1) (0 for p = 0).
double dpow(double x, int p) { return p == 0 ? 0.0 : p * std::pow(x, p - 1); }

}  // namespace

SurfaceFit fit_surface(const std::vector<Eigen::Vector2d>& points,
                       const SurfaceFitOptions& options) {
  options.validate();
  const int n = static_cast<int>(points.size());
  if (n < 3)
    throw std::invalid_argument("too few measuring points for any polynomial surface: " +
                                std::to_string(n) + " (a plane needs 3 not on one line)");
  SurfaceFit fit;
  fit.max_order_tried = options.max_order;
  Eigen::Vector2d lo = points[0], hi = points[0];
  for (const auto& p : points) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  fit.center = 0.5 * (lo + hi);
  fit.half_span = 0.5 * (hi - lo);
  // A degenerate span (all points on a line) is caught by the rank test below; keep the
  // scaling finite.
  for (int k = 0; k < 2; ++k)
    if (fit.half_span(k) <= 0) fit.half_span(k) = std::max(fit.half_span.maxCoeff(), 1.0);
  std::vector<Eigen::Vector2d> xi(points.size());
  for (size_t i = 0; i < points.size(); ++i)
    xi[i] = (points[i] - fit.center).cwiseQuotient(fit.half_span);

  // Per order, from the highest: the complete polynomial, else the largest set of its
  // terms the layout resolves with the power of each in-plane axis capped (a grid of 4
  // rows cannot carry y⁴ but carries x⁴, x³y, x²y², xy³ beside the cubic). Keeping what
  // each direction supports matters on coarse grids: dropping a whole order for one
  // direction's sake loses the other direction's curvature, and the joints' rotations.
  std::ostringstream why;
  for (int order = options.max_order; order >= 1; --order) {
    const auto complete = polynomial_terms(order);
    struct Candidate {
      int cap_x, cap_y;
      std::vector<std::pair<int, int>> terms;
    };
    // Capped sets keep one direction at the full order: with both capped below it they
    // hold no term of this order beyond the complete lower order, which the next pass fits.
    std::vector<Candidate> candidates;
    for (int cx = order; cx >= 1; --cx)
      for (int cy = order; cy >= 1; --cy) {
        if (cx < order && cy < order) continue;
        Candidate c{cx, cy, {}};
        for (const auto& t : complete)
          if (t.first <= cx && t.second <= cy) c.terms.push_back(t);
        candidates.push_back(std::move(c));
      }
    // Most terms first; among equals the more balanced caps, then x before y (stable).
    std::stable_sort(candidates.begin(), candidates.end(),
                     [](const Candidate& a, const Candidate& b) {
                       if (a.terms.size() != b.terms.size()) return a.terms.size() > b.terms.size();
                       return std::min(a.cap_x, a.cap_y) > std::min(b.cap_x, b.cap_y);
                     });
    std::string first_problem;
    for (const Candidate& c : candidates) {
      const int m = static_cast<int>(c.terms.size());
      if (n < m) {
        if (first_problem.empty())
          first_problem = "order " + std::to_string(order) + " needs " + std::to_string(m) +
                          " coefficients, there are " + std::to_string(n) + " points";
        continue;
      }
      Eigen::MatrixXd V = design_matrix(xi, c.terms);
      Eigen::JacobiSVD<Eigen::MatrixXd> svd(V, Eigen::ComputeThinU | Eigen::ComputeThinV);
      const Eigen::VectorXd s = svd.singularValues();
      const double rcond = s(m - 1) / s(0);
      if (rcond < options.min_reciprocal_condition) {
        if (first_problem.empty()) {
          std::ostringstream p;
          p << "order " << order << " is not resolved by the point layout (reciprocal condition "
            << rcond << ")";
          first_problem = p.str();
        }
        continue;
      }
      fit.order = order;
      fit.terms = c.terms;
      fit.degree_x = fit.degree_y = 0;
      for (const auto& t : c.terms)
        fit.degree_x = std::max(fit.degree_x, t.first),
        fit.degree_y = std::max(fit.degree_y, t.second);
      fit.condition_number = 1.0 / rcond;
      fit.design = V;
      fit.pseudo_inverse =
          svd.matrixV() * s.cwiseInverse().asDiagonal() * svd.matrixU().transpose();
      const bool full = m == static_cast<int>(complete.size());
      if (full && order == options.max_order) {
        why << "order " << order << " (the highest asked for) is supported by " << n << " points";
      } else if (full) {
        why << "order " << order << " is the highest supported";
      } else {
        why << first_problem << "; order " << order << " with x up to degree " << fit.degree_x
            << " and y up to degree " << fit.degree_y << " (" << m << " of its " << complete.size()
            << " terms, " << n << " points)";
      }
      fit.order_reason = why.str();
      return fit;
    }
    why << (first_problem.empty() ? "order " + std::to_string(order) + " is not supported"
                                  : first_problem)
        << "; ";
  }
  throw std::invalid_argument("too few measuring points for any polynomial surface: " + why.str() +
                              "a plane needs 3 points not on one line");
}

Eigen::Matrix<double, 3, Eigen::Dynamic> SurfaceFit::evaluation_operator(
    const Eigen::Vector2d& point) const {
  const Eigen::Vector2d xi = (point - center).cwiseQuotient(half_span);
  Eigen::Matrix<double, 3, Eigen::Dynamic> e(3, terms.size());
  for (size_t j = 0; j < terms.size(); ++j) {
    const auto [px, py] = terms[j];
    e(0, j) = std::pow(xi(0), px) * std::pow(xi(1), py);
    e(1, j) = dpow(xi(0), px) * std::pow(xi(1), py) / half_span(0);
    e(2, j) = std::pow(xi(0), px) * dpow(xi(1), py) / half_span(1);
  }
  return e * pseudo_inverse;
}

Eigen::VectorXd SurfaceFit::relative_residuals(const Eigen::MatrixXd& values) const {
  const Eigen::MatrixXd r = design * (pseudo_inverse * values) - values;
  Eigen::VectorXd out(values.cols());
  for (Eigen::Index j = 0; j < values.cols(); ++j) {
    const double v = values.col(j).norm();
    out(j) = v > 0 ? r.col(j).norm() / v : 0.0;
  }
  return out;
}

}  // namespace modalab::core::synthesis
