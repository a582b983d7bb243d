// core/synthesis/fbs: frequency-based substructuring (LM-FBS) (journal note 1).
// Each routine: a known answer, the invariant that defines it, and bad input.
#include "synthesis_test_util.h"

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
          EXPECT_NEAR(Yc(6 * a + d, 6 * b + d).real(), expected(a, b),
                      1e-10 * expected.cwiseAbs().maxCoeff())
              << f << " Hz";
  }
  // A spring left at 0 is not coupled; bad sizes throw naming the joint or the sizes.
  j.springs->k[5] = 0;
  EXPECT_EQ(joint_interface({j}, {{0, 6}}, 12).uncoupled_directions, 1);
  EXPECT_THAT(
      [&] {
        joint_interface({j}, {{0, 8}}, 12);
      },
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
  EXPECT_THAT(
      [] {
        frf_peaks({1, 2, 3}, {1, 0, 1});
      },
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
  for (const auto& [band, residual] :
       {std::pair{1000.0, false}, std::pair{200.0, false}, std::pair{200.0, true}}) {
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
      std::printf(
          "    %-12s truth %8.3f  modal %8.3f  LM-FBS %8.3f Hz (%+.3f %% vs modal, %+.2f %% vs "
          "truth)\n",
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
      parts.push_back(
          sim::paddle_receptance(kPaddle, {p}, sim::paddle_hinge_points(kPaddle, p), f, zeta));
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
          nodes_only.block(p * nodes, q * nodes, nodes, nodes) =
              Yc.block(offset[p], offset[q], nodes, nodes);
      out.push_back(nodes_only);
    }
    return out;
  };
  // Undamped, between modes: the exact coupled receptance.
  const std::vector<double> off{2.0, 9.0, 30.0};
  const auto coupled = couple(off, 0.0);
  const auto direct = sim::paddle_receptance(kPaddle, {0, 1, 2}, {}, off, 0.0);
  for (size_t k = 0; k < off.size(); ++k)
    EXPECT_LT((coupled[k] - direct.receptance[k]).norm(), 1e-6 * direct.receptance[k].norm())
        << off[k];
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
