// core/synthesis/surface_fit: polynomial surface fits and the measurement plane (journal note 1).
// Each routine: a known answer, the invariant that defines it, and bad input.
#include "synthesis_test_util.h"

TEST(SurfaceFit, ExactForAQuarticWithExactDerivatives) {
  // Coordinates far from the origin and unequal spans: the fit's internal scaling must
  // not matter. A quartic is in the order-4 basis, so value and slopes are exact up to
  // rounding (tolerance: condition number × ε × |w|).
  const Quartic q;
  const auto pts = grid(7, 5, 1.2, 1.0, 3.0, -0.5);
  std::vector<Eigen::Vector2d> local;
  Eigen::VectorXd w(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) w(i) = q(pts[i].x() - 3.0, pts[i].y());
  const SurfaceFit fit = fit_surface(pts);
  EXPECT_EQ(fit.order, 4);
  EXPECT_EQ(fit.terms.size(), 15u);
  EXPECT_LT(fit.condition_number, 1e3);
  for (const Eigen::Vector2d& p : {Eigen::Vector2d(3.2, 0.1), Eigen::Vector2d(4.2, 0.5),
                                   Eigen::Vector2d(3.0, -0.5), Eigen::Vector2d(3.77, 0.31)}) {
    const Eigen::Vector3d e = fit.evaluation_operator(p) * w;
    EXPECT_NEAR(e(0), q(p.x() - 3.0, p.y()), 1e-10);
    EXPECT_NEAR(e(1), q.dx(p.x() - 3.0, p.y()), 1e-9);
    EXPECT_NEAR(e(2), q.dy(p.x() - 3.0, p.y()), 1e-9);
  }
  EXPECT_LT(fit.relative_residuals(w)(0), 1e-12);
}

TEST(SurfaceFit, LayoutLimitsEachDirectionAndTheReasonSaysSo) {
  // Four rows of points cannot carry y⁴, seven columns carry x⁴: order 4 with y up to
  // y³ (14 of the 15 quartic terms), not order 3 in both directions.
  const SurfaceFit fit = fit_surface(grid(7, 4, 1.2, 1.0));
  EXPECT_EQ(fit.order, 4);
  EXPECT_EQ(fit.degree_x, 4);
  EXPECT_EQ(fit.degree_y, 3);
  EXPECT_EQ(fit.terms.size(), 14u);
  EXPECT_THAT(fit.order_reason, HasSubstr("order 4 is not resolved by the point layout"));
  EXPECT_THAT(fit.order_reason, HasSubstr("x up to degree 4 and y up to degree 3"));
  // Four columns and six rows: the other way round.
  const SurfaceFit tall = fit_surface(grid(4, 6, 1.0, 1.2));
  EXPECT_EQ(tall.degree_x, 3);
  EXPECT_EQ(tall.degree_y, 4);
  // A quartic in x times a linear in y is carried exactly by 4 rows: value and slopes.
  const auto pts = grid(6, 4, 1.2, 1.0);
  auto w_of = [](double x, double y) {
    return std::pow(x, 4) - 0.3 * std::pow(x, 3) * y + 0.2 * y * y * y;
  };
  Eigen::VectorXd w(Eigen::Index(pts.size()));
  for (size_t i = 0; i < pts.size(); ++i) w(Eigen::Index(i)) = w_of(pts[i].x(), pts[i].y());
  const SurfaceFit six_by_four = fit_surface(pts);
  const Eigen::Vector3d q = six_by_four.evaluation_operator({0.9, 0.35}) * w;
  EXPECT_NEAR(q(0), w_of(0.9, 0.35), 1e-10);
  EXPECT_NEAR(q(1), 4 * std::pow(0.9, 3) - 0.9 * 0.81 * 0.35, 1e-9);
  EXPECT_NEAR(q(2), -0.3 * std::pow(0.9, 3) + 0.6 * 0.35 * 0.35, 1e-9);
  // Six points (3 × 2): the complete quadratic needs y², which two rows cannot carry;
  // x² is kept beside the plane and xy: order 2 with y up to degree 1.
  const SurfaceFit six = fit_surface(grid(3, 2, 1.0, 1.0));
  EXPECT_EQ(six.order, 2);
  EXPECT_EQ(six.degree_y, 1);
  SurfaceFitOptions o;
  o.max_order = 2;
  EXPECT_EQ(fit_surface(grid(3, 3, 1.0, 1.0), o).order, 2);
  // A noise-free cubic on the 7 × 4 grid: still exact.
  Eigen::VectorXd c(28);
  const auto pts74 = grid(7, 4, 1.2, 1.0);
  for (int i = 0; i < 28; ++i)
    c(i) = std::pow(pts74[i].x(), 3) - pts74[i].x() * pts74[i].y() * pts74[i].y();
  const Eigen::Vector3d e = fit.evaluation_operator({0.5, 0.5}) * c;
  EXPECT_NEAR(e(1), 3 * 0.25 - 0.25, 1e-10);
  EXPECT_NEAR(e(2), -2 * 0.25, 1e-10);
}

TEST(SurfaceFit, TooFewOrCollinearPointsThrow) {
  EXPECT_THROW(fit_surface({{0, 0}, {1, 0}}), std::invalid_argument);
  EXPECT_THAT(
      [] {
        fit_surface({{0, 0}, {1, 1}, {2, 2}, {3, 3}});
      },
      ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("too few measuring points")));
  SurfaceFitOptions bad;
  bad.max_order = 9;
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

TEST(MeasurementPlane, PlaneNormalToTheMeasuredAxisByPrincipalAxes) {
  // Nodes in the plane x = 2 measured along X: the fit plane is (y, z), centred.
  std::vector<Eigen::Vector3d> pts;
  for (const auto& p : grid(5, 4, 0.8, 0.6)) pts.emplace_back(2.0, p.x(), p.y());
  const MeasurementPlane pl = measurement_plane(pts, Eigen::Vector3d::UnitX());
  EXPECT_NEAR(pl.tilt_deg, 0, 1e-9);
  EXPECT_NEAR(pl.flatness_rms_m, 0, 1e-12);
  EXPECT_NEAR(std::abs(pl.e1.dot(Eigen::Vector3d::UnitY())), 1, 1e-12);  // the long side
  EXPECT_NEAR(pl.e1.cross(pl.e2).dot(pl.normal), 1, 1e-12);              // right-handed
  EXPECT_NEAR(pl.origin.y(), 0.4, 1e-12);
  // Tilted nodes measured along Z: reported, not rejected.
  std::vector<Eigen::Vector3d> tilted;
  for (const auto& p : grid(5, 4, 1.0, 1.0)) tilted.emplace_back(p.x(), p.y(), 0.5 * p.x());
  EXPECT_NEAR(measurement_plane(tilted, Eigen::Vector3d::UnitZ()).tilt_deg,
              std::atan(0.5) * 180 / std::numbers::pi, 1e-9);
  EXPECT_THROW(measurement_plane(pts, Eigen::Vector3d::Zero()), std::invalid_argument);
}
