// core/synthesis: component mode synthesis from measured modes (journal note 1). Each
// routine: a known answer, the invariant that defines it, and bad input.
#include <numbers>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

#include "core/io/uff.h"
#include "core/modal/uff_modes.h"
#include "core/sim/paddle.h"
#include "core/synthesis/fbs.h"
#include "core/synthesis/joint_identification.h"
#include "core/synthesis/spec.h"
#include "core/synthesis/synthesis.h"

using namespace modalab::core;
using namespace modalab::core::synthesis;
using ::testing::HasSubstr;

namespace {

std::filesystem::path scratch(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  auto p = std::filesystem::temp_directory_path() /
           ("modalab_synth_" + std::string(info->name()) + "_" + name + "_" +
            std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p;
}

// A polynomial of total order 4 with fixed coefficients and its exact gradient.
struct Quartic {
  double operator()(double x, double y) const {
    return 0.3 - 1.2 * x + 0.7 * y + 0.5 * x * x - 0.8 * x * y + 0.25 * y * y + 0.9 * x * x * x -
           0.4 * x * y * y + 0.6 * x * x * x * x - 0.35 * x * x * y * y + 0.2 * y * y * y * y;
  }
  double dx(double x, double y) const {
    return -1.2 + x - 0.8 * y + 2.7 * x * x - 0.4 * y * y + 2.4 * x * x * x - 0.7 * x * y * y;
  }
  double dy(double x, double y) const {
    return 0.7 - 0.8 * x + 0.5 * y - 0.8 * x * y - 0.7 * x * x * y + 0.8 * y * y * y;
  }
};

std::vector<Eigen::Vector2d> grid(int nx, int ny, double lx, double ly, double x0 = 0,
                                  double y0 = 0) {
  std::vector<Eigen::Vector2d> p;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) p.emplace_back(x0 + lx * i / (nx - 1), y0 + ly * j / (ny - 1));
  return p;
}

const sim::PaddleOptions kPaddle{};

// The paddle's ground truth: every mode of the complete structure up to 60 Hz (well
// above the seventh), noise free.
const modal::ModalModel& paddle_truth() {
  static const modal::ModalModel truth = sim::paddle_modes(kPaddle, {0, 1, 2}, {100, 0, 1});
  return truth;
}

}  // namespace

// ---------------------------------------------------------------- polynomial surfaces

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
  auto w_of = [](double x, double y) { return std::pow(x, 4) - 0.3 * std::pow(x, 3) * y + 0.2 * y * y * y; };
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
  for (int i = 0; i < 28; ++i) c(i) = std::pow(pts74[i].x(), 3) - pts74[i].x() * pts74[i].y() * pts74[i].y();
  const Eigen::Vector3d e = fit.evaluation_operator({0.5, 0.5}) * c;
  EXPECT_NEAR(e(1), 3 * 0.25 - 0.25, 1e-10);
  EXPECT_NEAR(e(2), -2 * 0.25, 1e-10);
}

TEST(SurfaceFit, TooFewOrCollinearPointsThrow) {
  EXPECT_THROW(fit_surface({{0, 0}, {1, 0}}), std::invalid_argument);
  EXPECT_THAT([] { fit_surface({{0, 0}, {1, 1}, {2, 2}, {3, 3}}); },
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
  EXPECT_NEAR(pl.e1.cross(pl.e2).dot(pl.normal), 1, 1e-12);             // right-handed
  EXPECT_NEAR(pl.origin.y(), 0.4, 1e-12);
  // Tilted nodes measured along Z: reported, not rejected.
  std::vector<Eigen::Vector3d> tilted;
  for (const auto& p : grid(5, 4, 1.0, 1.0)) tilted.emplace_back(p.x(), p.y(), 0.5 * p.x());
  EXPECT_NEAR(measurement_plane(tilted, Eigen::Vector3d::UnitZ()).tilt_deg,
              std::atan(0.5) * 180 / std::numbers::pi, 1e-9);
  EXPECT_THROW(measurement_plane(pts, Eigen::Vector3d::Zero()), std::invalid_argument);
}

// ---------------------------------------------------------------- joint elements

TEST(BeamElement, CantileverTipStiffnessAgainstTextbook) {
  // An inclined beam in 3-D: clamping end a, the tip compliance in local axes is
  // L³/(3EI) for bending, L/EA axial, L/GJ torsion (Euler-Bernoulli, exact).
  const Eigen::Vector3d a(0.1, -0.2, 0.3), b(0.5, 0.4, -0.1);
  const BeamProperties beam{2e6, 30, 120, 15, Eigen::Vector3d(0, 0, 1)};
  const double L = (b - a).norm();
  const Matrix12d K = beam_stiffness_global(a, b, beam);
  const Eigen::Matrix<double, 6, 6> compliance = K.bottomRightCorner<6, 6>().inverse();
  const Eigen::Matrix3d R = beam_frame(a, b, beam.y_axis);
  Eigen::Matrix<double, 6, 6> T = Eigen::Matrix<double, 6, 6>::Zero();
  T.topLeftCorner<3, 3>() = R;
  T.bottomRightCorner<3, 3>() = R;
  const Eigen::Matrix<double, 6, 6> local = T * compliance * T.transpose();
  EXPECT_NEAR(local(0, 0), L / beam.EA, 1e-9 * L / beam.EA);
  EXPECT_NEAR(local(1, 1), L * L * L / (3 * beam.EIz), 1e-9 * L * L * L / (3 * beam.EIz));
  EXPECT_NEAR(local(2, 2), L * L * L / (3 * beam.EIy), 1e-9 * L * L * L / (3 * beam.EIy));
  EXPECT_NEAR(local(3, 3), L / beam.GJ, 1e-9 * L / beam.GJ);
  EXPECT_NEAR(local(5, 5), L / beam.EIz, 1e-9 * L / beam.EIz);  // tip moment -> rotation
  EXPECT_NEAR(local(1, 5), L * L / (2 * beam.EIz), 1e-9 * L * L / (2 * beam.EIz));
  // Local axes: x along a->b, y from y_axis made normal, z = x × y.
  EXPECT_NEAR(R.row(0).dot((b - a).normalized()), 1, 1e-12);
  EXPECT_NEAR(R.row(1).dot(R.row(0)), 0, 1e-12);
}

TEST(BeamElement, RigidBodyNullSpaceOfDimensionSix) {
  const Eigen::Vector3d a(0, 0, 0), b(0.3, 0.1, 0.05);
  const Matrix12d K = beam_stiffness_global(a, b, {1e7, 50, 70, 20, Eigen::Vector3d::UnitY()});
  EXPECT_LT((K - K.transpose()).cwiseAbs().maxCoeff(), 1e-9 * K.cwiseAbs().maxCoeff());
  Eigen::SelfAdjointEigenSolver<Matrix12d> es(K);
  const double top = es.eigenvalues().maxCoeff();
  int zero = 0;
  for (int i = 0; i < 12; ++i) {
    EXPECT_GT(es.eigenvalues()(i), -1e-10 * top);
    zero += es.eigenvalues()(i) < 1e-10 * top;
  }
  EXPECT_EQ(zero, 6);
  // The null space is the rigid motions: K · [T(a); T(b)] = 0.
  Eigen::Matrix<double, 12, 6> rigid;
  const Eigen::Vector3d ref(0.7, -0.3, 0.2);
  rigid.topRows<6>() = rigid_transfer(ref, a);
  rigid.bottomRows<6>() = rigid_transfer(ref, b);
  EXPECT_LT((K * rigid).cwiseAbs().maxCoeff(), 1e-9 * top);
}

TEST(BeamElement, BadInputThrows) {
  EXPECT_THROW(beam_stiffness_local(1, 1, 1, 1, 0), std::invalid_argument);
  EXPECT_THROW(beam_stiffness_local(-1, 1, 1, 1, 1), std::invalid_argument);
  EXPECT_THROW(beam_frame({0, 0, 0}, {0, 1, 0}, {0, 2, 0}), std::invalid_argument);
  Joint j;
  j.name = "hinge-7";
  j.a = {"A", {0, 0, 0}};
  j.b = {"B", {0, 0, 0}};
  j.beam = BeamProperties{1, 1, 1, 1, Eigen::Vector3d::UnitY()};
  EXPECT_THAT([&] { joint_stiffness(j); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("joint hinge-7")));
  j.beam.reset();
  j.springs = SpringProperties{{1, 2, 3, 4, 5, 6}};
  EXPECT_EQ(joint_stiffness(j)(2, 8), -3.0);
  j.b.point = {0.1, 0, 0};
  EXPECT_THROW(joint_stiffness(j), std::invalid_argument);  // springs need coincident points
}

// ---------------------------------------------------------------- rigid-body modes

TEST(RigidBodyModes, MassOrthonormalAgainstAPointMassBody) {
  // A cloud of point masses: its mass, centre and inertia tensor (about the centre) give
  // rigid modes whose kinetic energy over the points is ΦᵀMΦ = I.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1), um(0.1, 2);
  std::vector<Eigen::Vector3d> p(40);
  std::vector<double> m(40);
  RigidBodyProperties body;
  for (int i = 0; i < 40; ++i) {
    p[i] = {2 + u(rng), 0.5 * u(rng), 0.2 * u(rng)};
    m[i] = um(rng);
    body.mass_kg += m[i];
    body.center_m += m[i] * p[i];
  }
  body.center_m /= body.mass_kg;
  for (int i = 0; i < 40; ++i) {
    const Eigen::Vector3d r = p[i] - body.center_m;
    body.inertia_kg_m2 += m[i] * (r.squaredNorm() * Eigen::Matrix3d::Identity() - r * r.transpose());
  }
  const Eigen::MatrixXd T = rigid_body_modes(body, "cloud");
  ASSERT_EQ(T.cols(), 6);
  Eigen::MatrixXd gram = Eigen::MatrixXd::Zero(6, 6);
  for (int i = 0; i < 40; ++i) {
    const Eigen::MatrixXd u3 = (rigid_transfer(body.center_m, p[i]) * T).topRows(3);
    gram += m[i] * u3.transpose() * u3;
  }
  EXPECT_LT((gram - Eigen::MatrixXd::Identity(6, 6)).cwiseAbs().maxCoeff(), 1e-12);
  // A subset (the note's three out-of-plane modes) is mass-orthonormal too.
  body.motions = {false, false, true, true, true, false};
  const Eigen::MatrixXd T3 = rigid_body_modes(body, "cloud");
  ASSERT_EQ(T3.cols(), 3);
  EXPECT_LT((T3.transpose() * body.mass_matrix() * T3 - Eigen::Matrix3d::Identity()).norm(), 1e-12);
}

TEST(RigidBodyModes, ZeroStrainEnergyInAnyJoint) {
  // A beam and springs between points of one rigid body: no strain energy in any mode.
  RigidBodyProperties body = sim::paddle_panel_rigid_body(kPaddle, 1);
  const Eigen::MatrixXd T = rigid_body_modes(body, "B");
  const Eigen::Vector3d a(1.3, -0.3, 0), b(1.9, 0.4, 0.02);
  Eigen::MatrixXd ends(12, 6);
  ends.topRows(6) = rigid_transfer(body.center_m, a) * T;
  ends.bottomRows(6) = rigid_transfer(body.center_m, b) * T;
  const Matrix12d K = beam_stiffness_global(a, b, kPaddle.hinge);
  const Eigen::MatrixXd energy = ends.transpose() * K * ends;
  EXPECT_LT(energy.cwiseAbs().maxCoeff(), 1e-9 * K.cwiseAbs().maxCoeff());
  // Through the synthesis: component B joined to itself, the rigid coordinates' joint
  // stiffness vanishes, so the synthesized rigid modes stay at 0 Hz.
  auto comps = sim::paddle_components(kPaddle, {1});
  Joint self;
  self.name = "self";
  self.a = {"B", a};
  self.b = {"B", {1.9, 0.4, 0}};
  self.beam = kPaddle.hinge;
  const PreparedSynthesis prep = prepare_synthesis(comps, {self});
  const Eigen::MatrixXd rigid_cols = prep.joint_dofs[0].leftCols(6);
  EXPECT_LT((rigid_cols.transpose() * joint_stiffness(self) * rigid_cols).cwiseAbs().maxCoeff(),
            1e-9 * joint_stiffness(self).cwiseAbs().maxCoeff());
  EXPECT_THROW(rigid_body_modes(RigidBodyProperties{}, "nothing"), std::invalid_argument);
}

// ---------------------------------------------------------------- UFF conversion

TEST(UffModes, RoundTripKeepsFrequencyModalMassNameAndShape) {
  const modal::ModalModel m = sim::paddle_modes(kPaddle, {1}, {500, 0, 1});
  ASSERT_GE(m.modes.size(), 3u);
  const auto dir = scratch("uff");
  io::write_uff(dir / "b.uff", modal::uff_from_modal_model(m, sim::paddle_measurement_nodes(kPaddle, 1)));
  const io::UffFile back_file = io::read_uff(dir / "b.uff");
  EXPECT_EQ(back_file.nodes.size(), 35u);
  const modal::ModalModel back = modal::modal_model_from_uff(back_file, dir / "b.uff");
  // The DOFs are X, Y, Z of every node (values per node 3); X and Y are zero.
  ASSERT_EQ(back.dofs.size(), 3 * m.dofs.size());
  ASSERT_EQ(back.modes.size(), m.modes.size());
  for (size_t k = 0; k < m.modes.size(); ++k) {
    // E13.5 fields: 6 significant digits.
    EXPECT_NEAR(back.modes[k].frequency_hz, m.modes[k].frequency_hz, 1e-5 * m.modes[k].frequency_hz);
    EXPECT_NEAR(*back.modes[k].modal_mass, *m.modes[k].modal_mass, 1e-5 * *m.modes[k].modal_mass);
    EXPECT_EQ(back.modes[k].name, m.modes[k].name);
    for (size_t i = 0; i < m.dofs.size(); ++i)
      EXPECT_NEAR(back.modes[k].shape(3 * i + 2).real(), m.modes[k].shape(i).real(), 1e-5);
  }
  modal::ModalModel bad = m;
  bad.dofs[0].direction = 0;
  EXPECT_THROW(modal::uff_from_modal_model(bad, {}), std::invalid_argument);
  EXPECT_THROW(modal::modal_model_from_uff(io::UffFile{}, "empty.uff"), std::invalid_argument);
}

// ---------------------------------------------------------------- the reference paddle

TEST(PaddleSynthesis, FirstSevenModesWithinTwoPercentOfTheGroundTruth) {
  // Exact (noise-free) component modes up to 1000 Hz (about 10 times the seventh
  // structure mode; free-interface modes without residual flexibility converge slowly, see
  // docs/synthesis.md) measured on 7 × 5 grids, the hinges as built. 2 %: the note's own
  // agreement (Table 2) with real data is 1-8 %; with exact data only modal truncation and
  // the quartic fit remain, which give under 1 % here.
  const auto comps = sim::paddle_components(kPaddle, {0, 1, 2}, {1000, 0, 1});
  const auto joints = sim::paddle_hinges(kPaddle, {0, 1, 2});
  SynthesisResult r = synthesize(comps, joints);
  r.comparison = compare_with_test(r, paddle_truth(), {}, &r.warnings);
  ASSERT_GE(r.comparison.size(), 7u);
  for (int k = 0; k < 7; ++k) {
    const ComparisonRow& row = r.comparison[k];
    std::printf("  %-12s synthesis %8.3f Hz  truth %8.3f Hz  %+6.2f %%  MAC %.4f\n",
                row.name.c_str(), row.synthesis_hz, row.test_hz, row.error_percent, row.mac);
    ASSERT_GE(row.synthesis_mode, 0) << "test mode " << k + 1 << " unpaired";
    EXPECT_LT(std::abs(row.error_percent), 2.0) << row.name;
    EXPECT_GT(row.mac, 0.9) << row.name;
  }
  // Report: the fits used order 4 (7 × 5 points support it), rigid modes for B and C.
  ASSERT_EQ(r.components.size(), 3u);
  EXPECT_EQ(r.components[0].rigid_modes, 0);
  EXPECT_EQ(r.components[1].rigid_modes, 6);
  for (const auto& c : r.components)
    for (const auto& f : c.fits) EXPECT_EQ(f.order, 4) << c.name << " " << f.joint;
  // Invariant: the eigenvectors are M-orthonormal, so the modal masses are consistent.
  const PreparedSynthesis prep = prepare_synthesis(comps, joints);
  for (int k = 0; k < 7; ++k) {
    const Eigen::VectorXd& z = r.modes[k].coordinates;
    EXPECT_NEAR(z.dot(prep.modal_mass.cwiseProduct(z)), 1.0, 1e-9);
  }
}

TEST(PaddleSynthesis, RotatedStructureMeasuredAlongXGivesTheSameFrequencies) {
  // The whole paddle turned 90° about Y: the panels stand in planes x = const and the
  // lateral test measures along X. The synthesis must not care (plane detection, local
  // axes, rotations of the surface, rigid modes of a rotated inertia, beam frames).
  const Eigen::Matrix3d R = Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  auto comps = sim::paddle_components(kPaddle, {0, 1, 2}, {1000, 0, 1});
  auto joints = sim::paddle_hinges(kPaddle, {0, 1, 2});
  const SynthesisResult flat = synthesize(comps, joints);
  for (auto& c : comps) {
    for (auto& [id, p] : c.nodes) p = R * p;
    for (auto& d : c.modes.dofs) d.direction = 1;  // Z became +X
    if (c.rigid_body) {
      c.rigid_body->center_m = R * c.rigid_body->center_m;
      c.rigid_body->inertia_kg_m2 = R * c.rigid_body->inertia_kg_m2 * R.transpose();
    }
  }
  for (auto& j : joints) {
    j.a.point = R * j.a.point;
    j.b.point = R * j.b.point;
    j.beam->y_axis = R * j.beam->y_axis;
  }
  const SynthesisResult turned = synthesize(comps, joints);
  ASSERT_EQ(turned.modes.size(), flat.modes.size());
  for (size_t k = 0; k < 12; ++k)
    EXPECT_NEAR(turned.modes[k].frequency_hz, flat.modes[k].frequency_hz,
                1e-7 * flat.modes[k].frequency_hz + 1e-9);
  EXPECT_NEAR(std::abs(turned.components[0].plane.normal.x()), 1, 1e-12);
}

TEST(PaddleSynthesis, NoisyMeasurementStillAgreesAndWarnsNothingWrong) {
  // 1 % shape noise: the quartic averages it; frequencies within 3 %.
  const auto comps = sim::paddle_components(kPaddle, {0, 1, 2}, {1000, 0.01, 5});
  SynthesisResult r = synthesize(comps, sim::paddle_hinges(kPaddle, {0, 1, 2}));
  const auto rows = compare_with_test(r, paddle_truth());
  for (int k = 0; k < 5; ++k) {
    EXPECT_LT(std::abs(rows[k].error_percent), 3.0) << rows[k].name;
    EXPECT_GT(rows[k].mac, 0.9) << rows[k].name;
  }
}

// Held-out case (issue 13, finding 1): each panel measured out of plane only on a coarse
// 6 × 4 grid (24 points), 1 % shape noise, polynomial order 4. Four rows cannot carry y⁴;
// falling back to order 3 in both directions lost x⁴ and x³y along the panels' length:
// on the held-out three-panel paddle modes 4 and 7 came out 3.6-4.1 % off (a plain
// least-squares fit of the note's method: worst 3.4 %). Here the components are measured
// to 1000 Hz, about 12 times the seventh structure mode as in the test above (the held-out
// paddle's "120 Hz" was the same ratio for its lower modes; fewer component modes make
// free-interface truncation, not the fit, the largest error). Goal: the first 7 modes
// within 2 % for every noise seed, better than the order-3 fallback (measured: worst
// 3.8-4.1 % with it, 0.9-1.1 % keeping x⁴), and the fits report order 4 with one
// direction capped at degree 3.
TEST(PaddleSynthesis, CoarseSixByFourGridKeepsWhatEachDirectionSupports) {
  const sim::PaddleOptions coarse = sim::coarse_grid_paddle();
  ASSERT_EQ(coarse.measure_x, 6);
  ASSERT_EQ(coarse.measure_y, 4);
  const modal::ModalModel truth = sim::paddle_modes(coarse, {0, 1, 2}, {100, 0, 1});
  for (unsigned seed : {1u, 2u, 3u}) {
    auto comps = sim::paddle_components(coarse, {0, 1, 2}, {1000, 0.01, seed});
    auto worst_of = [&](const std::vector<Component>& components, bool print) {
      SynthesisResult r = synthesize(components, sim::paddle_hinges(coarse, {0, 1, 2}));
      const auto rows = compare_with_test(r, truth);
      EXPECT_GE(rows.size(), 7u);
      double worst = 0;
      for (size_t k = 0; k < 7 && k < rows.size(); ++k) {
        if (print)
          std::printf("  seed %u %-12s synthesis %8.3f Hz  truth %8.3f Hz  %+6.2f %%  MAC %.4f\n", seed,
                      rows[k].name.c_str(), rows[k].synthesis_hz, rows[k].test_hz, rows[k].error_percent, rows[k].mac);
        EXPECT_GE(rows[k].synthesis_mode, 0) << "seed " << seed << " test mode " << k + 1 << " unpaired";
        EXPECT_GT(rows[k].mac, 0.9) << "seed " << seed << " " << rows[k].name;
        worst = std::max(worst, std::abs(rows[k].error_percent));
      }
      return std::pair(worst, r);
    };
    const auto [worst, r] = worst_of(comps, true);
    EXPECT_LT(worst, 2.0) << "seed " << seed;
    for (const auto& c : r.components)
      for (const auto& f : c.fits) {
        EXPECT_EQ(f.order, 4) << c.name << " " << f.joint;
        EXPECT_EQ(std::min(f.degree_x, f.degree_y), 3) << c.name << " " << f.joint;
        EXPECT_EQ(std::max(f.degree_x, f.degree_y), 4) << c.name << " " << f.joint;
        EXPECT_THAT(f.order_reason, HasSubstr("up to degree 3")) << f.order_reason;
      }
    for (auto& c : comps) c.polynomial_order = 3;  // what the old fallback fitted
    const double worst_cubic = worst_of(comps, false).first;
    EXPECT_LT(worst, worst_cubic) << "seed " << seed;
  }
}

// ---------------------------------------------------------------- joint identification

TEST(JointIdentification, HingeBendingStiffnessFromATwoComponentTest) {
  // The A+B test (truth, hinges as built) against a synthesis whose hinges start 2.5 ×
  // too stiff out of plane: the identified factor brings EIy back within 10 %.
  const auto comps = sim::paddle_components(kPaddle, {0, 1}, {1000, 0, 1});
  const modal::ModalModel ab_test = sim::paddle_modes(kPaddle, {0, 1}, {100, 0, 2});
  auto joints = sim::paddle_hinges(kPaddle, {0, 1});
  for (auto& j : joints) j.beam->EIy *= 2.5;
  IdentificationOptions o;
  o.parameters = {{{"J1", "J2"}, "EIy", "hinge EIy"}};
  const IdentificationResult r = identify_joint_stiffness(comps, joints, ab_test, o);
  ASSERT_EQ(r.parameters.size(), 1u);
  const double identified = joints[0].beam->EIy * r.parameters[0].factor;
  std::printf("  EIy identified %.3f N·m² (true %.3f), factor %.4f ± %.4f (a priori ± %.4f), "
              "%d iterations, cost %.3g -> %.3g\n",
              identified, kPaddle.hinge.EIy, r.parameters[0].factor, r.parameters[0].factor_std,
              r.parameters[0].factor_std_prior, r.iterations, r.initial_cost, r.final_cost);
  EXPECT_NEAR(identified, kPaddle.hinge.EIy, 0.1 * kPaddle.hinge.EIy);
  EXPECT_NEAR(r.joints[0].beam->EIy, identified, 1e-12 * identified);
  EXPECT_LT(r.final_cost, r.initial_cost);
  EXPECT_GT(r.parameters[0].factor_std_prior, 0);
  EXPECT_TRUE(std::isfinite(r.parameters[0].factor_std));
  // The first test mode's frequency error shrank.
  EXPECT_LT(std::abs(r.final_comparison[0].error_percent),
            std::abs(r.initial_comparison[0].error_percent));

  IdentificationOptions bad = o;
  bad.parameters[0].quantity = "kx";
  EXPECT_THAT([&] { identify_joint_stiffness(comps, joints, ab_test, bad); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("joint J1")));
  bad.parameters[0] = {{"J9"}, "EIy", ""};
  EXPECT_THROW(identify_joint_stiffness(comps, joints, ab_test, bad), std::invalid_argument);
}

TEST(SharedDofMac, KnownValuesAndAnInvisibleShapeIsZeroNotNoise) {
  // Columns: the test shape itself scaled (MAC 1), an orthogonal one (0), one at 45° (0.5),
  // and rounding noise 1e-13 (an in-plane mode seen by a lateral test): 0, not whatever
  // the ratio of noise gives.
  Eigen::MatrixXd t(4, 1);
  t << 1, 2, 0, -1;
  Eigen::MatrixXd s(4, 4);
  const Eigen::Vector4d ortho(2, -1, 5, 0);
  const Eigen::Vector4d half = t.col(0).normalized() + ortho.normalized();
  s.col(0) = -3 * t.col(0);
  s.col(1) = ortho;
  s.col(2) = half;
  s.col(3) = 1e-13 * t.col(0);
  const Eigen::MatrixXd mac = mac_at_shared_dofs(t, s);
  EXPECT_NEAR(mac(0, 0), 1.0, 1e-15);
  EXPECT_NEAR(mac(0, 1), 0.0, 1e-15);
  EXPECT_NEAR(mac(0, 2), 0.5, 1e-15);
  EXPECT_EQ(mac(0, 3), 0.0);
  // The invariant: MAC is symmetric in scale and sign of either shape.
  EXPECT_NEAR(mac_at_shared_dofs(-7 * t, s)(0, 2), mac(0, 2), 1e-15);
  EXPECT_THAT([&] { mac_at_shared_dofs(t, s.topRows(3)); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("3 synthesized rows")));
}

TEST(JointIdentification, FromTheDemoSpecWithAnInPlaneModeTheTestCannotSee) {
  // spec_ab_identify.json: the hinges' EIy stated twice too stiff. Past the second torsion
  // lies B's in-plane rigid motion on the hinges (EA, EIz: 87.8 Hz, independent of EIy),
  // zero at the lateral test's DOFs but for rounding noise. The noise must not pair with
  // a test mode, or the MAC residual jumps between evaluations and the fit cannot move.
  const auto dir = scratch("identify");
  const sim::PaddleCase files = sim::write_paddle_case(dir);
  const SynthesisSpec spec = read_synthesis_spec(files.spec_ab_identify);
  ASSERT_EQ(spec.identify.size(), 1u);
  ASSERT_TRUE(spec.test.has_value());
  const SynthesisResult given = synthesize(spec.components, spec.joints);
  const SharedDofs shared = shared_dofs(given.dofs, *spec.test);
  const Eigen::MatrixXd shapes = shared.synthesis_shapes(given.modes);
  const Eigen::MatrixXd mac = mac_at_shared_dofs(shared.test_shapes(*spec.test), shapes);
  int invisible = -1;
  for (Eigen::Index k = 0; k < shapes.cols(); ++k)
    if (shapes.col(k).norm() < 1e-9 * shapes.colwise().norm().maxCoeff()) {
      invisible = static_cast<int>(k);
      break;
    }
  ASSERT_GE(invisible, 0) << "the in-plane mode is gone from the case";
  EXPECT_NEAR(given.modes[invisible].frequency_hz, 87.83, 0.1);
  EXPECT_EQ(mac.col(invisible).maxCoeff(), 0.0);

  IdentificationOptions o;
  o.parameters = spec.identify;
  const IdentificationResult r = identify_joint_stiffness(spec.components, spec.joints, *spec.test, o);
  const double identified = r.joints[0].beam->EIy;
  std::printf("  EIy identified %.3f N·m² (true %.3f, stated %.3f), factor %.4f ± %.4f, %d iterations\n",
              identified, kPaddle.hinge.EIy, spec.joints[0].beam->EIy, r.parameters[0].factor,
              r.parameters[0].factor_std, r.iterations);
  EXPECT_TRUE(r.converged) << r.termination;
  EXPECT_NEAR(identified, kPaddle.hinge.EIy, 0.1 * kPaddle.hinge.EIy);
  // The data determine the factor: its a-priori sigma is a fraction of it, not 1e-8 (the
  // symptom of a residual that jumps) and not infinite.
  EXPECT_GT(r.parameters[0].factor_std_prior, 1e-4 * r.parameters[0].factor);
  EXPECT_LT(r.parameters[0].factor_std_prior, 0.1 * r.parameters[0].factor);
  for (const ComparisonRow& row : r.final_comparison) {
    ASSERT_GE(row.synthesis_mode, 0) << row.name;
    EXPECT_NE(row.synthesis_mode, invisible) << row.name;
    EXPECT_LT(std::abs(row.error_percent), 1.0) << row.name;
  }
}

// ---------------------------------------------------------------- spec and JSON

TEST(SynthesisSpec, DemoCaseFromFilesMatchesTheInMemorySynthesis) {
  const auto dir = scratch("case");
  const sim::PaddleCase files = sim::write_paddle_case(dir);
  const SynthesisSpec spec = read_synthesis_spec(files.spec);
  ASSERT_EQ(spec.components.size(), 3u);
  ASSERT_EQ(spec.joints.size(), 4u);
  ASSERT_TRUE(spec.test.has_value());
  SynthesisResult r = synthesize(spec.components, spec.joints);
  r.comparison = compare_with_test(r, *spec.test, {}, &r.warnings);
  for (int k = 0; k < 7; ++k) {
    EXPECT_LT(std::abs(r.comparison[k].error_percent), 2.0) << r.comparison[k].name;
    EXPECT_GT(r.comparison[k].mac, 0.9);
  }
  const nlohmann::json j = synthesis_result_to_json(r);
  ASSERT_TRUE(j.contains("modes") && j.contains("comparison"));
  EXPECT_TRUE(j["modes"][0].contains("frequency_hz"));
  EXPECT_TRUE(j["modes"][0]["shape"][0].contains("node"));
  for (const char* key : {"synthesis_hz", "test_hz", "error_percent", "mac", "name"})
    EXPECT_TRUE(j["comparison"][0].contains(key)) << key;
  EXPECT_EQ(j["components"][1]["rigid_modes"], 6);
  EXPECT_EQ(j["components"][0]["fits"][0]["order"], 4);
  // The two-component spec reads too.
  EXPECT_EQ(read_synthesis_spec(files.spec_ab).joints.size(), 2u);
}

namespace {

// A spec text from the demo case with one edit applied to its JSON.
std::string edited_spec(const std::filesystem::path& spec_file,
                        const std::function<void(nlohmann::json&)>& edit) {
  std::ifstream f(spec_file);
  nlohmann::json j = nlohmann::json::parse(f);
  edit(j);
  return j.dump();
}

}  // namespace

TEST(SynthesisSpec, BadSpecsNameTheComponentJointOrMode) {
  const auto dir = scratch("bad");
  const sim::PaddleCase files = sim::write_paddle_case(dir);
  auto parse_and_prepare = [&](const std::function<void(nlohmann::json&)>& edit) {
    const SynthesisSpec s = parse_synthesis_spec(edited_spec(files.spec, edit), dir, "spec.json");
    prepare_synthesis(s.components, s.joints);
  };
  using ::testing::ThrowsMessage;
  // A free component without rigid_body.
  EXPECT_THAT([&] { parse_and_prepare([](auto& j) { j["components"][1].erase("rigid_body"); }); },
              ThrowsMessage<std::invalid_argument>(
                  ::testing::AllOf(HasSubstr("component B"), HasSubstr("rigid_body"))));
  // A joint point far outside its component's nodes.
  EXPECT_THAT(
      [&] {
        parse_and_prepare([](auto& j) { j["joints"][2]["b"]["point"] = {9.0, 0.3, 0.0}; });
      },
      ThrowsMessage<std::invalid_argument>(
          ::testing::AllOf(HasSubstr("joint J3"), HasSubstr("component C"), HasSubstr("outside"))));
  // A joint naming an unknown component.
  EXPECT_THAT([&] { parse_and_prepare([](auto& j) { j["joints"][0]["a"]["component"] = "Z"; }); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("joint J1")));
  // Beam and springs both given.
  EXPECT_THAT(
      [&] {
        parse_and_prepare([](auto& j) { j["joints"][1]["springs"] = {{"kx", 1.0}}; });
      },
      ThrowsMessage<std::invalid_argument>(HasSubstr("joint J2")));
  // A bad boundary keyword, a bad polynomial order.
  EXPECT_THAT([&] { parse_and_prepare([](auto& j) { j["components"][0]["boundary"] = "clamped"; }); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("component A")));
  EXPECT_THAT([&] { parse_and_prepare([](auto& j) { j["components"][2]["polynomial_order"] = 0; }); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("component C")));

  // Modes without modal mass: a modes file written with modal mass 0.
  {
    modal::ModalModel m = sim::paddle_modes(kPaddle, {2}, {1000, 0, 1});
    m.modes[1].modal_mass.reset();
    io::write_uff(dir / "C_nomass.uff",
                  modal::uff_from_modal_model(m, sim::paddle_measurement_nodes(kPaddle, 2)));
    EXPECT_THAT(
        [&] { parse_and_prepare([](auto& j) { j["components"][2]["modes"] = "C_nomass.uff"; }); },
        ThrowsMessage<std::invalid_argument>(
            ::testing::AllOf(HasSubstr("component C"), HasSubstr("mode 2"), HasSubstr("modal mass"))));
  }
  // Too few measuring points: a component measured at two nodes only.
  {
    modal::ModalModel m = sim::paddle_modes(kPaddle, {0}, {1000, 0, 1});
    const auto nodes = sim::paddle_measurement_nodes(kPaddle, 0);
    m.dofs.resize(2);
    for (auto& mode : m.modes) mode.shape.conservativeResize(2);
    io::write_uff(dir / "A_two.uff", modal::uff_from_modal_model(m, {nodes[0], nodes[1]}));
    EXPECT_THAT(
        [&] { parse_and_prepare([](auto& j) { j["components"][0]["modes"] = "A_two.uff"; }); },
        ThrowsMessage<std::invalid_argument>(
            ::testing::AllOf(HasSubstr("component A"), HasSubstr("too few measuring points"))));
  }
  // A missing modes file names the component; broken JSON names the file.
  EXPECT_THAT([&] { parse_and_prepare([](auto& j) { j["components"][1]["modes"] = "nope.uff"; }); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("component B")));
  EXPECT_THAT([&] { parse_synthesis_spec("{\"components\": [", dir, "spec.json"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("spec.json")));
  // A boundary that is not a string is named, not nlohmann's type_error.
  EXPECT_THAT([&] { parse_and_prepare([](auto& j) { j["components"][0]["boundary"] = 3; }); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("\"boundary\" must be")));
  // A number beyond double's range is not JSON a double can hold (a fuzz finding: it
  // escaped as nlohmann's out_of_range).
  EXPECT_THAT([&] { parse_synthesis_spec("{\"components\": [{\"x\": 0.7e999999999}]}", dir, "spec.json"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("spec.json: not JSON")));
  // "identify": an unknown joint, an unknown quantity, no test to identify from.
  auto with_identify = [](const nlohmann::json& entry) {
    return [entry](nlohmann::json& j) { j["identify"] = nlohmann::json::array({entry}); };
  };
  EXPECT_THAT([&] { parse_and_prepare(with_identify({{"joints", {"J1", "J9"}}, {"quantity", "EIy"}})); },
              ThrowsMessage<std::invalid_argument>(
                  ::testing::AllOf(HasSubstr("identify[0]"), HasSubstr("J9"))));
  EXPECT_THAT([&] { parse_and_prepare(with_identify({{"joints", {"J1"}}, {"quantity", "stiffness"}})); },
              ThrowsMessage<std::invalid_argument>(
                  ::testing::AllOf(HasSubstr("identify[0]"), HasSubstr("stiffness"))));
  EXPECT_THAT(
      [&] {
        parse_and_prepare([&](nlohmann::json& j) {
          with_identify({{"joints", {"J1"}}, {"quantity", "EIy"}})(j);
          j.erase("test");
        });
      },
      ThrowsMessage<std::invalid_argument>(HasSubstr("needs a \"test\"")));
}

// ---------------------------------------------------------------- residual flexibility

namespace {

// The paddle's components measured to `band_hz`, each with its exact (FE) residual
// flexibility at its hinge points when `with_residual`.
std::vector<Component> paddle_components_with_residual(double band_hz, bool with_residual,
                                                       const std::vector<int>& panels = {0, 1, 2}) {
  auto comps = sim::paddle_components(kPaddle, panels, {band_hz, 0, 1});
  if (with_residual)
    for (size_t c = 0; c < comps.size(); ++c)
      comps[c].residual_flexibility = sim::paddle_residual_flexibility(
          kPaddle, panels[c], sim::paddle_hinge_points(kPaddle, panels[c]), band_hz);
  return comps;
}

// Frequency errors (%) of the first seven truth modes.
std::vector<double> first_seven_errors(const SynthesisResult& r) {
  const auto rows = compare_with_test(r, paddle_truth());
  std::vector<double> e;
  for (int k = 0; k < 7; ++k) {
    EXPECT_GE(rows[k].synthesis_mode, 0) << rows[k].name << " unpaired";
    EXPECT_GT(rows[k].mac, 0.9) << rows[k].name;
    e.push_back(rows[k].error_percent);
  }
  return e;
}

double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

}  // namespace

TEST(ResidualFlexibility, CorrectsTheTruncationOfComponentsMeasuredTo200Hz) {
  // Components measured only to 200 Hz (A: few modes, B and C: their first elastic modes):
  // the hinge attachments are too stiff and the torsion modes too high. The exact residual
  // of the modes above 200 Hz, in series with the hinges, brings them back.
  const auto joints = sim::paddle_hinges(kPaddle, {0, 1, 2});
  const auto truncated = paddle_components_with_residual(200, false);
  const auto corrected = paddle_components_with_residual(200, true);
  const SynthesisResult plain = synthesize(truncated, joints);
  const SynthesisResult fixed = synthesize(corrected, joints);
  EXPECT_FALSE(plain.residual_flexibility_applied);
  EXPECT_TRUE(fixed.residual_flexibility_applied);
  const auto e0 = first_seven_errors(plain), e1 = first_seven_errors(fixed);
  const auto rows = compare_with_test(fixed, paddle_truth());
  for (int k = 0; k < 7; ++k)
    std::printf("  %-12s truth %8.3f Hz  200 Hz modes %+7.2f %%  + residual %+7.2f %%\n",
                rows[k].name.c_str(), rows[k].test_hz, e0[k], e1[k]);
  std::printf("  largest |error|: %.2f %% -> %.2f %%\n", max_abs(e0), max_abs(e1));
  EXPECT_GT(max_abs(e0), 5.0);            // truncation matters at 200 Hz
  EXPECT_LT(max_abs(e1), 0.25 * max_abs(e0));  // the correction removes most of it
  EXPECT_EQ(fixed.components[1].residual_source, "fe");
  EXPECT_GT(fixed.components[1].residual_max_rotation, 0);
  // The option switches it off: the same components without it give the plain result.
  SynthesisOptions off;
  off.use_residual_flexibility = false;
  const SynthesisResult same = synthesize(corrected, joints, off);
  for (int k = 0; k < 7; ++k)
    EXPECT_NEAR(same.modes[k].frequency_hz, plain.modes[k].frequency_hz,
                1e-12 * plain.modes[k].frequency_hz);
}

TEST(ResidualFlexibility, AllModesKeptLeaveNoResidualAndChangeNothing) {
  // Measured "to infinity" (every FE mode of each panel): R = 0 exactly and the series
  // formula K_J (I + R K_J)⁻¹ is K_J, so the frequencies are those without it (the
  // stacked path is still taken: a is flagged as corrected).
  const double all = 1e9;
  const auto r = sim::paddle_residual_flexibility(kPaddle, 1, sim::paddle_hinge_points(kPaddle, 1), all);
  EXPECT_EQ(r.matrix.cwiseAbs().maxCoeff(), 0.0);
  const auto comps = paddle_components_with_residual(all, true, {0, 1});
  auto without = comps;
  for (auto& c : without) c.residual_flexibility.reset();
  const auto joints = sim::paddle_hinges(kPaddle, {0, 1});
  const SynthesisResult a = synthesize(comps, joints), b = synthesize(without, joints);
  EXPECT_TRUE(a.residual_flexibility_applied);
  // Same K up to the order of summation; dsyevd on ~480 coordinates whose ω² span 1e10
  // resolves the lowest eigenvalues to ~ε·1e10 relative: 1e-7.
  for (size_t k = 0; k < 10; ++k)
    EXPECT_NEAR(a.modes[k].frequency_hz, b.modes[k].frequency_hz, 1e-7 * b.modes[k].frequency_hz);
}

namespace {

// B's 6 × 6 rigid-body compliance in the A + B synthesis: centre motion per centre load,
// through B's rigid coordinates, T (K⁻¹)_rr Tᵀ (the load enters B's rigid coordinates only:
// its inertia-distributed form is orthogonal to B's elastic modes).
Eigen::Matrix<double, 6, 6> synthesized_compliance_of_b(const std::vector<Component>& comps,
                                                        const std::vector<Joint>& joints,
                                                        const SynthesisOptions& o = {}) {
  const PreparedSynthesis prep = prepare_synthesis(comps, joints, o);
  const Eigen::MatrixXd K = assemble_stiffness(prep, joints, o);
  const Eigen::MatrixXd Kinv = K.ldlt().solve(Eigen::MatrixXd::Identity(K.rows(), K.cols()));
  std::vector<int> rigid;
  for (size_t i = 0; i < prep.coordinates.size(); ++i)
    if (prep.coordinates[i].component == 1 && prep.coordinates[i].rigid) rigid.push_back(static_cast<int>(i));
  const Eigen::MatrixXd T = rigid_body_modes(*comps[1].rigid_body, "B");
  Eigen::MatrixXd Krr(rigid.size(), rigid.size());
  for (size_t i = 0; i < rigid.size(); ++i)
    for (size_t k = 0; k < rigid.size(); ++k) Krr(i, k) = Kinv(rigid[i], rigid[k]);
  return T * Krr * T.transpose();
}

}  // namespace

TEST(ResidualFlexibility, ExactResidualMakesTheStaticCompliancePastTheJointsExact) {
  // The invariant that defines the correction: statically, what the truncated modes miss is
  // exactly R, so with the exact R the static compliance through the hinges is that of the
  // directly solved structure. A + B, B loaded at its centre (force and moments distributed
  // like its inertia, which reach the joints through B's rigid motion alone).
  // Measured to 60 Hz (A: its first bending mode, B: rigid only) the kept modes' joint
  // DOFs are exact up to the quartic fit of one smooth mode: 0.1 %. Measured to 200 Hz the
  // quartic fit of the kept modes at the hinge points (A's torsion near its clamped root)
  // leaves about 1.5 % in twist (rx): 2 %, and at least 5 × less than without.
  const auto joints = sim::paddle_hinges(kPaddle, {0, 1});
  const Eigen::Matrix<double, 6, 6> truth = sim::paddle_rigid_body_compliance(kPaddle, {0, 1}, 1);
  const char* names[6] = {"tx", "ty", "tz", "rx", "ry", "rz"};
  for (const auto& [band, tolerance] : {std::pair{60.0, 0.1}, std::pair{200.0, 2.0}}) {
    const auto x0 = synthesized_compliance_of_b(paddle_components_with_residual(band, false, {0, 1}), joints);
    const auto x1 = synthesized_compliance_of_b(paddle_components_with_residual(band, true, {0, 1}), joints);
    for (int i = 0; i < 6; ++i) {
      const double e0 = 100 * (x0(i, i) - truth(i, i)) / truth(i, i);
      const double e1 = 100 * (x1(i, i) - truth(i, i)) / truth(i, i);
      std::printf("  %.0f Hz %s: truth %.4g  truncated %+8.3f %%  + exact residual %+7.3f %%\n", band,
                  names[i], truth(i, i), e0, e1);
      EXPECT_LT(std::abs(e1), tolerance) << band << " Hz " << names[i];
      if (i >= 2 && i <= 4) {
        EXPECT_LT(std::abs(e1), std::abs(e0)) << band << " Hz " << names[i];
      }
    }
    // Twisting B (rx) loads A's tip and the fittings: the truncation shows most there.
    EXPECT_LT(x0(3, 3), truth(3, 3) * 0.9) << band;
    EXPECT_LT(std::abs(x1(3, 3) - truth(3, 3)), 0.2 * std::abs(x0(3, 3) - truth(3, 3))) << band;
  }
}

TEST(ResidualFlexibility, FromTheUpperResidualsOfAFit) {
  // The components' modes carry an FRF fit's upper residual at every measuring point (here
  // the exact one of the modes above 200 Hz): translations only at the nearest driving
  // points, or rotations too from the surface in both indices.
  const auto joints = sim::paddle_hinges(kPaddle, {0, 1, 2});
  sim::MeasureOptions m{200, 0, 1};
  m.upper_residual = true;
  const auto comps = sim::paddle_components(kPaddle, {0, 1, 2}, m);
  const auto e_plain = first_seven_errors(synthesize(paddle_components_with_residual(200, false), joints));
  const SynthesisResult t = synthesize(comps, joints);
  EXPECT_TRUE(t.residual_flexibility_applied);
  EXPECT_THAT(t.components[1].residual_source, HasSubstr("translations"));
  EXPECT_EQ(t.components[1].residual_max_rotation, 0);
  SynthesisOptions surf;
  surf.residual_rotations_from_surface = true;
  const SynthesisResult s = synthesize(comps, joints, surf);
  const auto e_t = first_seven_errors(t), e_s = first_seven_errors(s);
  const auto e_exact = first_seven_errors(synthesize(paddle_components_with_residual(200, true), joints));
  const auto rows = compare_with_test(t, paddle_truth());
  for (int k = 0; k < 7; ++k)
    std::printf("  %-12s none %+7.2f %%  UR translations %+7.2f %%  UR surface %+7.2f %%  exact %+7.2f %%\n",
                rows[k].name.c_str(), e_plain[k], e_t[k], e_s[k], e_exact[k]);
  // Translations alone help (the attachments' lateral flexibility) by about half, not as
  // much as the exact residual, whose rotations matter for the hinges' moments. The
  // surface's rotations get close to the exact figures, partly by cancelling errors (its
  // bending modes fall below the truth: the smoothed residual is too soft there).
  EXPECT_LT(max_abs(e_t), 0.7 * max_abs(e_plain));
  EXPECT_GT(max_abs(e_t), 2 * max_abs(e_exact));
  EXPECT_LT(max_abs(e_s), 0.25 * max_abs(e_plain));
  // Bad input: rotations from a residual that is not square over the measured DOFs.
  auto partial = comps;
  partial[1].modes.references.resize(3);
  partial[1].modes.upper_residual.conservativeResize(Eigen::NoChange, 3);
  EXPECT_THAT([&] { synthesize(partial, joints, surf); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  ::testing::AllOf(HasSubstr("component B"), HasSubstr("reference"))));
}

TEST(ResidualFlexibility, BadMatricesNameTheComponent) {
  using ::testing::AllOf;
  using ::testing::ThrowsMessage;
  const auto joints = sim::paddle_hinges(kPaddle, {0, 1});
  auto comps = paddle_components_with_residual(200, true, {0, 1});
  auto with = [&](const std::function<void(ResidualFlexibility&)>& edit) {
    auto c = comps;
    edit(*c[1].residual_flexibility);
    prepare_synthesis(c, joints);
  };
  EXPECT_THAT([&] { with([](auto& r) { r.matrix(2, 9) += 1e-3; }); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("component B"), HasSubstr("not symmetric"))));
  EXPECT_THAT([&] { with([](auto& r) { r.matrix(2, 2) = -1e-6; }); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("component B"), HasSubstr("semi-definite"))));
  EXPECT_THAT([&] {
    with([](auto& r) {
      // Symmetric with a positive diagonal but indefinite: a cross term too large.
      const double c = 2 * std::sqrt(r.matrix(2, 2) * r.matrix(8, 8));
      r.matrix(2, 8) = r.matrix(8, 2) = c;
    });
  }, ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("component B"), HasSubstr("semi-definite"))));
  EXPECT_THAT([&] { with([](auto& r) { r.matrix.conservativeResize(6, 6); }); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("component B"), HasSubstr("6 DOFs per point"))));
  // A residual point that is no joint end: a warning, no residual there.
  {
    auto c = comps;
    c[1].residual_flexibility->points[0].x() += 0.01;
    const PreparedSynthesis p = prepare_synthesis(c, joints);
    bool warned = false;
    for (const auto& w : p.warnings) warned = warned || w.find("residual flexibility") != std::string::npos;
    EXPECT_TRUE(warned);
  }
  // In a spec: the key, its shape errors and the semi-definiteness name the component.
  const auto dir = scratch("residual");
  const sim::PaddleCase files = sim::write_paddle_case(dir);
  auto parse = [&](const nlohmann::json& residual) {
    return parse_synthesis_spec(edited_spec(files.spec, [&](auto& j) {
                                  j["components"][1]["residual_flexibility"] = residual;
                                }), dir, "spec.json");
  };
  const auto& R = *comps[1].residual_flexibility;
  nlohmann::json blocks = nlohmann::json::array(), points = nlohmann::json::array();
  for (size_t k = 0; k < R.points.size(); ++k) {
    points.push_back({R.points[k].x(), R.points[k].y(), R.points[k].z()});
    nlohmann::json b = nlohmann::json::array();
    for (int i = 0; i < 6; ++i) {
      nlohmann::json row = nlohmann::json::array();
      for (int j = 0; j < 6; ++j) row.push_back(R.matrix(6 * k + i, 6 * k + j));
      b.push_back(row);
    }
    blocks.push_back(b);
  }
  const SynthesisSpec ok = parse({{"points", points}, {"blocks", blocks}});
  ASSERT_TRUE(ok.components[1].residual_flexibility.has_value());
  EXPECT_EQ(ok.components[1].residual_flexibility->source, "spec");
  EXPECT_NEAR(ok.components[1].residual_flexibility->matrix(2, 2), R.matrix(2, 2), 1e-12 * R.matrix(2, 2));
  EXPECT_EQ(ok.components[1].residual_flexibility->matrix(2, 8), 0.0);  // blocks: no coupling
  EXPECT_THAT([&] { parse({{"points", points}}); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("spec.json"), HasSubstr("component B"),
                                                         HasSubstr("matrix"))));
  nlohmann::json bad = blocks;
  bad[0][2][2] = -1.0;
  EXPECT_THAT([&] { parse({{"points", points}, {"blocks", bad}}); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("component B"), HasSubstr("semi-definite"))));
  bad = blocks;
  bad[1].erase(5);
  EXPECT_THAT([&] { parse({{"points", points}, {"blocks", bad}}); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("component B"), HasSubstr("block 2"))));
}

// ---------------------------------------------------------------- LM-FBS

TEST(LmFbs, TwoMassesOnSpringsAgainstTheAssembledTwoDofSystem) {
  // Known answer: m1 on a spring k1 to ground (isotropic, 6 DOFs) and a free m2, joined by
  // isotropic springs k: Y_c = ([k1 + k, -k; -k, k] - ω² diag(m1, m2))⁻¹ in every direction.
  const double m1 = 2, k1 = 5e4, m2 = 0.5, k = 2e4;
  Joint j;
  j.name = "S";
  j.a = {"one", Eigen::Vector3d(0.1, 0.2, 0.3)};
  j.b = {"two", j.a.point};
  j.springs = SpringProperties{{k, k, k, k, k, k}};
  const FbsInterface itf = joint_interface({j}, {{0, 6}}, 12);
  EXPECT_EQ(itf.B.rows(), 6);
  EXPECT_EQ(itf.uncoupled_directions, 0);
  for (double f : {1.0, 17.0, 29.3, 80.0}) {
    const double w = 2 * std::numbers::pi * f;
    Eigen::MatrixXcd Y = Eigen::MatrixXcd::Zero(12, 12);
    Y.topLeftCorner(6, 6).diagonal().setConstant(1.0 / (k1 - w * w * m1));
    Y.bottomRightCorner(6, 6).diagonal().setConstant(-1.0 / (w * w * m2));
    const Eigen::MatrixXcd Yc = lm_fbs(Y, itf);
    Eigen::Matrix2d Z;
    Z << k1 + k - w * w * m1, -k, -k, k - w * w * m2;
    const Eigen::Matrix2d expected = Z.inverse();
    for (int d = 0; d < 6; ++d)
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b)
          EXPECT_NEAR(Yc(6 * a + d, 6 * b + d).real(), expected(a, b), 1e-10 * expected.cwiseAbs().maxCoeff())
              << f << " Hz";
  }
  // A spring left at 0 is not coupled; bad sizes throw naming the joint or the sizes.
  j.springs->k[5] = 0;
  EXPECT_EQ(joint_interface({j}, {{0, 6}}, 12).uncoupled_directions, 1);
  EXPECT_THAT([&] { joint_interface({j}, {{0, 8}}, 12); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("joint S")));
  EXPECT_THROW(lm_fbs(Eigen::MatrixXcd::Zero(10, 10), itf), std::invalid_argument);
}

TEST(LmFbs, BeamInterfaceReproducesTheBeamStiffness) {
  // The invariant behind the joint form: Bᵀ Γ⁻¹ B = K_joint for an inclined beam.
  Joint j;
  j.name = "beam";
  j.a = {"one", Eigen::Vector3d(0, 0, 0)};
  j.b = {"two", Eigen::Vector3d(0.12, -0.05, 0.07)};
  j.beam = BeamProperties{2e6, 20, 200, 20, Eigen::Vector3d::UnitY()};
  const FbsInterface itf = joint_interface({j}, {{0, 6}}, 12);
  EXPECT_EQ(itf.B.rows(), 6);
  const Eigen::MatrixXd K = itf.B.transpose() * itf.flexibility.cwiseInverse().asDiagonal() * itf.B;
  const Matrix12d expected = joint_stiffness(j);
  EXPECT_LT((K - expected).cwiseAbs().maxCoeff(), 1e-9 * expected.cwiseAbs().maxCoeff());
}

TEST(LmFbs, FrfPeaksRefineBetweenLines) {
  // A single-DOF receptance |1/(k - ω²m + iωc)|² sampled at 1 % steps: the parabola in
  // log-log finds the peak f_n √(1 - 2ζ²) to well under a line spacing.
  const double fn = 12.345, zeta = 0.01;
  std::vector<double> f, v;
  for (double x = 10; x < 15; x *= 1.01) {
    const double r = x / fn;
    f.push_back(x);
    v.push_back(1.0 / (std::pow(1 - r * r, 2) + std::pow(2 * zeta * r, 2)));
  }
  const auto peaks = frf_peaks(f, v);
  ASSERT_EQ(peaks.size(), 1u);
  EXPECT_NEAR(peaks[0], fn * std::sqrt(1 - 2 * zeta * zeta), 1e-3 * fn);
  EXPECT_THROW(frf_peaks({1, 2}, {1}), std::invalid_argument);
  EXPECT_THAT([] { frf_peaks({1, 2, 3}, {1, 0, 1}); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("line 2")));
}

namespace {

// Log-spaced lines from f0 to f1 (Hz), ratio `step` between lines.
std::vector<double> log_grid(double f0, double f1, double step) {
  std::vector<double> f;
  for (double x = f0; x <= f1; x *= step) f.push_back(x);
  return f;
}

// The peak nearest to f.
double nearest(const std::vector<double>& peaks, double f) {
  double best = 0;
  for (double p : peaks)
    if (best == 0 || std::abs(p - f) < std::abs(best - f)) best = p;
  return best;
}

// Indices of the corner node (x end, y = +W/2) of each panel in a synthesis's DOFs.
std::vector<int> corner_inputs(const std::vector<SynthesisDof>& dofs) {
  std::vector<int> in;
  for (size_t i = 0; i < dofs.size(); ++i)
    for (int p = 0; p < 3; ++p)
      if (dofs[i].dof.node == (p + 1) * 1000 + kPaddle.measure_x * kPaddle.measure_y)
        in.push_back(static_cast<int>(i));
  return in;
}

}  // namespace

TEST(LmFbs, FrfsFromTheComponentModesCoupleLikeTheModalSynthesis) {
  // The same data both ways: FRFs synthesised from the measured modes (and the exact
  // residual), coupled by LM-FBS at 0.1 % log-spaced lines, against the modal synthesis.
  // The two couplings are algebraically the same (Woodbury), so the peaks differ by the
  // peak picking (well under the 0.1 % line spacing) and the 1 % modal damping (peak shift
  // ~ζ² = 1e-4): 0.1 % tolerance. Against the truth: the modal synthesis's own errors.
  const auto joints = sim::paddle_hinges(kPaddle, {0, 1, 2});
  for (const auto& [band, residual] : {std::pair{1000.0, false}, std::pair{200.0, false},
                                       std::pair{200.0, true}}) {
    const auto comps = paddle_components_with_residual(band, residual);
    const SynthesisResult modal = synthesize(comps, joints);
    const auto rows = compare_with_test(modal, paddle_truth());
    FbsOptions o;
    o.frequencies_hz = log_grid(0.3, 90, 1.001);
    o.inputs = corner_inputs(modal.dofs);
    ASSERT_EQ(o.inputs.size(), 3u);
    const FbsResult fbs = fbs_synthesize(comps, joints, o);
    EXPECT_EQ(fbs.residual_flexibility_applied, residual);
    std::printf("  components to %.0f Hz%s (%zu lines, max condition %.3g):\n", band,
                residual ? " + exact residual" : "", o.frequencies_hz.size(), fbs.max_condition);
    for (int k = 0; k < 7; ++k) {
      const double peak = nearest(fbs.peaks_hz, rows[k].synthesis_hz);
      std::printf("    %-12s truth %8.3f  modal %8.3f  LM-FBS %8.3f Hz (%+.3f %% vs modal, %+.2f %% vs truth)\n",
                  rows[k].name.c_str(), rows[k].test_hz, rows[k].synthesis_hz, peak,
                  100 * (peak - rows[k].synthesis_hz) / rows[k].synthesis_hz,
                  100 * (peak - rows[k].test_hz) / rows[k].test_hz);
      EXPECT_NEAR(peak, rows[k].synthesis_hz, 1e-3 * rows[k].synthesis_hz) << rows[k].name;
    }
  }
}

TEST(LmFbs, MeasuredComponentFrfsCoupleToTheDirectlySolvedStructure) {
  // "Measured" FRFs: each panel's exact receptance (all its modes, so no truncation) at
  // its measuring nodes and at 6 DOFs of each hinge fitting, the rotations included (an
  // idealised rotational measurement). Coupled with the hinges by LM-FBS they are the
  // directly solved structure: undamped, off resonance, to rounding (1e-6 relative);
  // with 1 % modal damping on the panels' modes and a 2 % loss factor on the hinges the
  // peaks are the truth's frequencies within 0.1 % (damping shifts them by ~ζ²; lines at
  // 0.1 % around each mode, the peak refined between them).
  const auto joints = sim::paddle_hinges(kPaddle, {0, 1, 2});
  const modal::ModalModel& truth = paddle_truth();
  auto couple = [&](const std::vector<double>& f, double zeta) {
    std::vector<sim::PaddleReceptance> parts;
    std::vector<Eigen::Index> offset;
    Eigen::Index total = 0;
    for (int p = 0; p < 3; ++p) {
      parts.push_back(sim::paddle_receptance(kPaddle, {p}, sim::paddle_hinge_points(kPaddle, p), f, zeta));
      offset.push_back(total);
      total += parts.back().receptance[0].rows();
    }
    const Eigen::Index nodes = kPaddle.measure_x * kPaddle.measure_y;
    // Hinge points per panel in hinge order: A: J1a J2a; B: J1b J2b J3a J4a; C: J3b J4b.
    const std::vector<std::array<Eigen::Index, 2>> ends{
        {offset[0] + nodes, offset[1] + nodes},
        {offset[0] + nodes + 6, offset[1] + nodes + 6},
        {offset[1] + nodes + 12, offset[2] + nodes},
        {offset[1] + nodes + 18, offset[2] + nodes + 6}};
    const FbsInterface itf = joint_interface(joints, ends, total);
    std::vector<Eigen::MatrixXcd> out;
    for (size_t k = 0; k < f.size(); ++k) {
      Eigen::MatrixXcd Y = Eigen::MatrixXcd::Zero(total, total);
      for (int p = 0; p < 3; ++p) {
        const auto& R = parts[p].receptance[k];
        Y.block(offset[p], offset[p], R.rows(), R.cols()) = R;
      }
      const Eigen::MatrixXcd Yc = lm_fbs(Y, itf, zeta > 0 ? 2 * zeta : 0.0);
      // Keep the measuring nodes only, in panel order (as paddle_receptance of all three).
      Eigen::MatrixXcd nodes_only(3 * nodes, 3 * nodes);
      for (int p = 0; p < 3; ++p)
        for (int q = 0; q < 3; ++q)
          nodes_only.block(p * nodes, q * nodes, nodes, nodes) = Yc.block(offset[p], offset[q], nodes, nodes);
      out.push_back(nodes_only);
    }
    return out;
  };
  // Undamped, between modes: the exact coupled receptance.
  const std::vector<double> off{2.0, 9.0, 30.0};
  const auto coupled = couple(off, 0.0);
  const auto direct = sim::paddle_receptance(kPaddle, {0, 1, 2}, {}, off, 0.0);
  for (size_t k = 0; k < off.size(); ++k)
    EXPECT_LT((coupled[k] - direct.receptance[k]).norm(), 1e-6 * direct.receptance[k].norm()) << off[k];
  // Damped, around each of the first seven modes: the peaks.
  for (int m = 0; m < 7; ++m) {
    const double ft = truth.modes[m].frequency_hz;
    std::vector<double> f;
    for (int i = -20; i <= 20; ++i) f.push_back(ft * (1 + 1e-3 * i));
    const auto frfs = couple(f, 0.01);
    std::vector<double> indicator;
    for (const auto& Y : frfs) indicator.push_back(Y.squaredNorm());
    const double peak = nearest(frf_peaks(f, indicator), ft);
    std::printf("  %-12s truth %8.3f Hz  LM-FBS of component FRFs %8.3f Hz (%+.3f %%)\n",
                truth.modes[m].name.c_str(), ft, peak, 100 * (peak - ft) / ft);
    EXPECT_NEAR(peak, ft, 1e-3 * ft) << truth.modes[m].name;
  }
  // A frequency grid that is not ascending is an error naming the field.
  FbsOptions bad;
  bad.frequencies_hz = {2, 1};
  EXPECT_THAT([&] { fbs_synthesize(paddle_components_with_residual(1000, false), joints, bad); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("frequencies_hz")));
}

TEST(ResidualFlexibility, DemoCaseSpecCarriesItAndMatchesTheInMemorySynthesis) {
  // write_paddle_case with the exact residuals in spec.json: read back through the spec
  // parser (full 6p × 6p "matrix"), the synthesis is the in-memory one, and the JSON says so.
  const auto dir = scratch("case200");
  sim::PaddleCaseOptions co;
  co.component_test.max_frequency_hz = 200;
  co.residual_flexibility = true;
  const SynthesisSpec spec = read_synthesis_spec(sim::write_paddle_case(dir, kPaddle, co).spec);
  ASSERT_TRUE(spec.components[1].residual_flexibility.has_value());
  EXPECT_EQ(spec.components[1].residual_flexibility->points.size(), 4u);
  const SynthesisResult files = synthesize(spec.components, spec.joints);
  const SynthesisResult memory =
      synthesize(paddle_components_with_residual(200, true), sim::paddle_hinges(kPaddle, {0, 1, 2}));
  ASSERT_EQ(files.modes.size(), memory.modes.size());
  for (size_t k = 0; k < 10; ++k)
    // UFF 55 stores shapes, frequencies and modal masses to 6 digits (E13.5); the surface
    // fits amplify that by their condition number (< 1e3): 1e-3 relative.
    EXPECT_NEAR(files.modes[k].frequency_hz, memory.modes[k].frequency_hz,
                1e-3 * memory.modes[k].frequency_hz);
  const nlohmann::json j = synthesis_result_to_json(files);
  EXPECT_TRUE(j["residual_flexibility_applied"].get<bool>());
  EXPECT_EQ(j["components"][2]["residual_flexibility"]["source"], "spec");
  EXPECT_GT(j["components"][2]["residual_flexibility"]["max_rotation_rad_per_nm"].get<double>(), 0);
}
