// core/synthesis/joint_stiffness_identification: joint stiffness from a test of joined components
// (journal note 1). Each routine: a known answer, the invariant that defines it, and bad input.
#include "synthesis_test_util.h"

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
  std::printf(
      "  EIy identified %.3f N·m² (true %.3f), factor %.4f ± %.4f (a priori ± %.4f), "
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
  const IdentificationResult r =
      identify_joint_stiffness(spec.components, spec.joints, *spec.test, o);
  const double identified = r.joints[0].beam->EIy;
  std::printf(
      "  EIy identified %.3f N·m² (true %.3f, stated %.3f), factor %.4f ± %.4f, %d iterations\n",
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
