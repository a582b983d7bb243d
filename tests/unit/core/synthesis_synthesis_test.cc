// core/synthesis/synthesis: component mode synthesis of the reference paddle against its ground
// truth (journal note 1). Each routine: a known answer, the invariant that defines it, and bad
// input.
#include "synthesis_test_util.h"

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
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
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
          std::printf("  seed %u %-12s synthesis %8.3f Hz  truth %8.3f Hz  %+6.2f %%  MAC %.4f\n",
                      seed, rows[k].name.c_str(), rows[k].synthesis_hz, rows[k].test_hz,
                      rows[k].error_percent, rows[k].mac);
        EXPECT_GE(rows[k].synthesis_mode, 0)
            << "seed " << seed << " test mode " << k + 1 << " unpaired";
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
