// core/synthesis/joint_element: beam and spring joint elements (journal note 1).
// Each routine: a known answer, the invariant that defines it, and bad input.
#include "synthesis_test_util.h"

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
