// core/synthesis/rigid_body: rigid-body modes of measured components (journal note 1).
// Each routine: a known answer, the invariant that defines it, and bad input.
#include "synthesis_test_util.h"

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
    body.inertia_kg_m2 +=
        m[i] * (r.squaredNorm() * Eigen::Matrix3d::Identity() - r * r.transpose());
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
