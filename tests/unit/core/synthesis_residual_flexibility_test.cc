// core/synthesis/residual_flexibility: the truncation correction of components measured to a band
// (journal note 1). Each routine: a known answer, the invariant that defines it, and bad input.
#include "synthesis_test_util.h"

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
  EXPECT_GT(max_abs(e0), 5.0);                 // truncation matters at 200 Hz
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
  const auto r =
      sim::paddle_residual_flexibility(kPaddle, 1, sim::paddle_hinge_points(kPaddle, 1), all);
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
    if (prep.coordinates[i].component == 1 && prep.coordinates[i].rigid)
      rigid.push_back(static_cast<int>(i));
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
    const auto x0 =
        synthesized_compliance_of_b(paddle_components_with_residual(band, false, {0, 1}), joints);
    const auto x1 =
        synthesized_compliance_of_b(paddle_components_with_residual(band, true, {0, 1}), joints);
    for (int i = 0; i < 6; ++i) {
      const double e0 = 100 * (x0(i, i) - truth(i, i)) / truth(i, i);
      const double e1 = 100 * (x1(i, i) - truth(i, i)) / truth(i, i);
      std::printf("  %.0f Hz %s: truth %.4g  truncated %+8.3f %%  + exact residual %+7.3f %%\n",
                  band, names[i], truth(i, i), e0, e1);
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
  const auto e_plain =
      first_seven_errors(synthesize(paddle_components_with_residual(200, false), joints));
  const SynthesisResult t = synthesize(comps, joints);
  EXPECT_TRUE(t.residual_flexibility_applied);
  EXPECT_THAT(t.components[1].residual_source, HasSubstr("translations"));
  EXPECT_EQ(t.components[1].residual_max_rotation, 0);
  SynthesisOptions surf;
  surf.residual_rotations_from_surface = true;
  const SynthesisResult s = synthesize(comps, joints, surf);
  const auto e_t = first_seven_errors(t), e_s = first_seven_errors(s);
  const auto e_exact =
      first_seven_errors(synthesize(paddle_components_with_residual(200, true), joints));
  const auto rows = compare_with_test(t, paddle_truth());
  for (int k = 0; k < 7; ++k)
    std::printf(
        "  %-12s none %+7.2f %%  UR translations %+7.2f %%  UR surface %+7.2f %%  exact %+7.2f "
        "%%\n",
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
              ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("component B"), HasSubstr("not symmetric"))));
  EXPECT_THAT([&] { with([](auto& r) { r.matrix(2, 2) = -1e-6; }); },
              ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("component B"), HasSubstr("semi-definite"))));
  EXPECT_THAT(
      [&] {
        with([](auto& r) {
          // Symmetric with a positive diagonal but indefinite: a cross term too large.
          const double c = 2 * std::sqrt(r.matrix(2, 2) * r.matrix(8, 8));
          r.matrix(2, 8) = r.matrix(8, 2) = c;
        });
      },
      ThrowsMessage<std::invalid_argument>(
          AllOf(HasSubstr("component B"), HasSubstr("semi-definite"))));
  EXPECT_THAT([&] { with([](auto& r) { r.matrix.conservativeResize(6, 6); }); },
              ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("component B"), HasSubstr("6 DOFs per point"))));
  // A residual point that is no joint end: a warning, no residual there.
  {
    auto c = comps;
    c[1].residual_flexibility->points[0].x() += 0.01;
    const PreparedSynthesis p = prepare_synthesis(c, joints);
    bool warned = false;
    for (const auto& w : p.warnings)
      warned = warned || w.find("residual flexibility") != std::string::npos;
    EXPECT_TRUE(warned);
  }
  // In a spec: the key, its shape errors and the semi-definiteness name the component.
  const auto dir = scratch("residual");
  const sim::PaddleCase files = sim::write_paddle_case(dir);
  auto parse = [&](const nlohmann::json& residual) {
    return parse_synthesis_spec(
        edited_spec(files.spec,
                    [&](auto& j) { j["components"][1]["residual_flexibility"] = residual; }),
        dir, "spec.json");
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
  EXPECT_NEAR(ok.components[1].residual_flexibility->matrix(2, 2), R.matrix(2, 2),
              1e-12 * R.matrix(2, 2));
  EXPECT_EQ(ok.components[1].residual_flexibility->matrix(2, 8), 0.0);  // blocks: no coupling
  EXPECT_THAT(
      [&] {
        parse({{"points", points}});
      },
      ThrowsMessage<std::invalid_argument>(
          AllOf(HasSubstr("spec.json"), HasSubstr("component B"), HasSubstr("matrix"))));
  nlohmann::json bad = blocks;
  bad[0][2][2] = -1.0;
  EXPECT_THAT(
      [&] {
        parse({{"points", points}, {"blocks", bad}});
      },
      ThrowsMessage<std::invalid_argument>(
          AllOf(HasSubstr("component B"), HasSubstr("semi-definite"))));
  bad = blocks;
  bad[1].erase(5);
  EXPECT_THAT(
      [&] {
        parse({{"points", points}, {"blocks", bad}});
      },
      ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("component B"), HasSubstr("block 2"))));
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
  const SynthesisResult memory = synthesize(paddle_components_with_residual(200, true),
                                            sim::paddle_hinges(kPaddle, {0, 1, 2}));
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
