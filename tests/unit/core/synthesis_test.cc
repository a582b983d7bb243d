// core/synthesis: component mode synthesis from measured modes (journal note 1). Each
// routine: a known answer, the invariant that defines it, and bad input.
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
  for (const Eigen::Vector2d p : {Eigen::Vector2d(3.2, 0.1), Eigen::Vector2d(4.2, 0.5),
                                  Eigen::Vector2d(3.0, -0.5), Eigen::Vector2d(3.77, 0.31)}) {
    const Eigen::Vector3d e = fit.evaluation_operator(p) * w;
    EXPECT_NEAR(e(0), q(p.x() - 3.0, p.y()), 1e-10);
    EXPECT_NEAR(e(1), q.dx(p.x() - 3.0, p.y()), 1e-9);
    EXPECT_NEAR(e(2), q.dy(p.x() - 3.0, p.y()), 1e-9);
  }
  EXPECT_LT(fit.relative_residuals(w)(0), 1e-12);
}

TEST(SurfaceFit, LayoutLimitsTheOrderAndTheReasonSaysSo) {
  // Four rows of points cannot carry y⁴: order 3 is the highest the layout supports.
  const SurfaceFit fit = fit_surface(grid(7, 4, 1.2, 1.0));
  EXPECT_EQ(fit.order, 3);
  EXPECT_THAT(fit.order_reason, HasSubstr("order 4 is not resolved by the point layout"));
  // Six points cannot carry the 10 cubic coefficients: order 2.
  const SurfaceFit six = fit_surface(grid(3, 2, 1.0, 1.0));
  EXPECT_EQ(six.order, 1);  // two rows also cannot carry y²
  SurfaceFitOptions o;
  o.max_order = 2;
  EXPECT_EQ(fit_surface(grid(3, 3, 1.0, 1.0), o).order, 2);
  // Noise-free cubic fitted with order 3 on the 7 × 4 grid: still exact.
  Eigen::VectorXd w(28);
  const auto pts = grid(7, 4, 1.2, 1.0);
  for (int i = 0; i < 28; ++i) w(i) = std::pow(pts[i].x(), 3) - pts[i].x() * pts[i].y() * pts[i].y();
  const Eigen::Vector3d e = fit.evaluation_operator({0.5, 0.5}) * w;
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
              std::atan(0.5) * 180 / M_PI, 1e-9);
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
  const Eigen::Matrix3d R = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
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
}
