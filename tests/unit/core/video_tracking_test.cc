// Point tracking on rendered speckle recordings with known motion (video_test_util.h):
// the displacement the camera saw is the one the renderer applied, sub-pixel exact.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/modal/fit.h"
#include "core/video/tracking.h"
#include "tests/unit/core/video_test_util.h"

namespace modalab::core::video {
namespace {

namespace t = modalab::test;

constexpr int kWidth = 160, kHeight = 80;
// Read noise 8 counts RMS of a 12-bit sensor (0.2 % of full scale), then 12-bit quantisation.
constexpr double kNoise = 8;
constexpr int kBits = 12;

constexpr TrackingMethod kMethods[] = {TrackingMethod::kLucasKanade,
                                       TrackingMethod::kSimplifiedOpticalFlow,
                                       TrackingMethod::kTemplateMatching};

std::vector<ImagePoint> test_points() {
  return grid_points({20, 20, 140, 60}, 20, kWidth, kHeight, 21);
}

TEST(PointTracking, TheReferenceFrameItselfGivesZeroAndQualityOne) {
  std::mt19937 rng(1);
  const auto image = t::speckle_image(kWidth, kHeight, 0.05, 11);
  const io::Frame ref = t::render(image, {}, kNoise, kBits, rng);
  for (TrackingMethod m : kMethods) {
    TrackingOptions o;
    o.method = m;
    PointTracker tracker(ref, test_points(), o);
    std::vector<PointResult> r;
    tracker.track(ref, r);
    // LK and SOF: exactly zero (no error, no step). NCC: the peak is at zero shift with
    // correlation 1, but the windowed correlation is not symmetric about its peak, so the
    // fitted vertex sits a few hundredths of a pixel off (its bound below).
    const double tolerance = m == TrackingMethod::kTemplateMatching ? 0.1 : 1e-6;
    for (const auto& p : r) {
      EXPECT_FALSE(p.lost) << to_string(m);
      EXPECT_NEAR(p.dx, 0, tolerance) << to_string(m);
      EXPECT_NEAR(p.dy, 0, tolerance) << to_string(m);
      EXPECT_NEAR(p.quality, 1, 1e-4) << to_string(m);
    }
  }
}

// A whole-pixel shift moves the (exactly rendered) pixels themselves: every method must give
// the integer back, to the convergence tolerance.
TEST(PointTracking, WholePixelShiftsComeBackExactly) {
  std::mt19937 rng(2);
  const auto image = t::speckle_image(kWidth, kHeight, 0.05, 12);
  const io::Frame ref = t::render(image, {}, 0, 0, rng);
  for (TrackingMethod m : {TrackingMethod::kLucasKanade, TrackingMethod::kTemplateMatching}) {
    TrackingOptions o;
    o.method = m;
    PointTracker tracker(ref, test_points(), o);
    std::vector<PointResult> r;
    for (auto [sx, sy] : {std::pair{1, 0}, {-2, 1}, {0, -1}}) {
      tracker.track(t::render(image, t::rigid(sx, sy), 0, 0, rng), r);
      for (const auto& p : r) {
        ASSERT_FALSE(p.lost);
        const double tolerance = m == TrackingMethod::kTemplateMatching ? 0.1 : 1e-3;
        EXPECT_NEAR(p.dx, sx, tolerance) << to_string(m);
        EXPECT_NEAR(p.dy, sy, tolerance) << to_string(m);
      }
    }
  }
}

struct Errors {
  double rms = 0, max = 0;
  int lost = 0;
};

// Tracks frames of rigid sub-pixel shifts drawn in [-limit, limit]² in sequence.
Errors track_shifts(TrackingMethod method, double limit, int frames, unsigned seed,
                    int search_px = 8) {
  std::mt19937 rng(seed);
  const auto image = t::speckle_image(kWidth, kHeight, 0.05, seed + 100);
  const io::Frame ref = t::render(image, {}, kNoise, kBits, rng);
  TrackingOptions o;
  o.method = method;
  o.search_px = search_px;
  PointTracker tracker(ref, test_points(), o);
  std::uniform_real_distribution<double> u(-limit, limit);
  std::vector<PointResult> r;
  Errors e;
  double sum = 0;
  int n = 0;
  for (int k = 0; k < frames; ++k) {
    const double sx = u(rng), sy = u(rng);
    tracker.track(t::render(image, t::rigid(sx, sy), kNoise, kBits, rng), r);
    for (const auto& p : r) {
      if (p.lost) {
        ++e.lost;
        continue;
      }
      const double ex = p.dx - sx, ey = p.dy - sy;
      sum += ex * ex + ey * ey;
      n += 2;
      e.max = std::max({e.max, std::abs(ex), std::abs(ey)});
    }
  }
  e.rms = std::sqrt(sum / n);
  return e;
}

// The figure: RMS error <= 0.01 px for motions up to 1 px with Lucas-Kanade on
// noisy 12-bit frames. The noise floor is σ_noise / sqrt(Σ|∇T|²) ≈ 8 / 4000 = 0.002 px
// per component for these subsets; the cubic B-spline's bias on these small speckles is
// about 0.001 px (Keys' cubic convolution, tried first, gave 0.010 px noise-free).
TEST(PointTracking, LucasKanadeSubPixelMotionWithNoiseAndQuantisation) {
  const Errors e = track_shifts(TrackingMethod::kLucasKanade, 1.0, 40, 3);
  EXPECT_EQ(e.lost, 0);
  EXPECT_LE(e.rms, 0.01);
  EXPECT_LE(e.max, 0.04);
  std::printf("LK |d| <= 1 px: RMS %.4f px, max %.4f px\n", e.rms, e.max);
}

// One linearised step: its error is second order in the motion, |d|² |∇²I| / |∇I| ~ d² / r
// for speckles of radius r ~ 2 px: <= 0.005 px at 0.1 px, plus the noise floor.
TEST(PointTracking, SimplifiedOpticalFlowForSmallMotions) {
  const Errors e = track_shifts(TrackingMethod::kSimplifiedOpticalFlow, 0.1, 40, 4);
  EXPECT_EQ(e.lost, 0);
  EXPECT_LE(e.rms, 0.01);
  std::printf("SOF |d| <= 0.1 px: RMS %.4f px, max %.4f px\n", e.rms, e.max);
}

// A correlation peak refined by a fitted quadric is biased by the window's asymmetry about
// the peak (content entering and leaving the search window) and toward whole pixels
// ("pixel locking"): a few hundredths of a pixel for speckles a few pixels wide. Measured
// on these recordings: 0.019 px RMS, 0.11 px at worst.
TEST(PointTracking, TemplateMatchingForLargeMotions) {
  const Errors e =
      track_shifts(TrackingMethod::kTemplateMatching, 6.0, 40, 5, 14);  // frames jump up to 12 px
  EXPECT_EQ(e.lost, 0);
  EXPECT_LE(e.rms, 0.03);
  EXPECT_LE(e.max, 0.15);
  std::printf("NCC |d| <= 6 px: RMS %.4f px, max %.4f px\n", e.rms, e.max);
}

TEST(PointTracking, OccludedOrDepartedPointsAreLostNotWrong) {
  std::mt19937 rng(6);
  const auto image = t::speckle_image(kWidth, kHeight, 0.05, 16);
  const io::Frame ref = t::render(image, {}, kNoise, kBits, rng);
  for (TrackingMethod m : kMethods) {
    TrackingOptions o;
    o.method = m;
    const std::vector<ImagePoint> points{{30, 40}, {80, 40}, {130, 40}};
    PointTracker tracker(ref, points, o);
    // A dark patch (something passing in front of the camera) over the first point.
    io::Frame f = t::render(image, t::rigid(0.05, 0.05), kNoise, kBits, rng);
    for (int y = 25; y < 56; ++y)
      for (int x = 15; x < 46; ++x)
        f.pixels[y * kWidth + x] = 40.0f + static_cast<float>((x * 7 + y * 3) % 5);
    std::vector<PointResult> r;
    tracker.track(f, r);
    EXPECT_TRUE(r[0].lost) << to_string(m);
    EXPECT_TRUE(std::isnan(r[0].dx) && std::isnan(r[0].dy)) << to_string(m);
    EXPECT_NE(r[0].why, LostReason::kNone)
        << to_string(m);  // LK: no convergence; NCC: no peak inside
    for (int i : {1, 2}) {
      EXPECT_FALSE(r[i].lost) << to_string(m);
      EXPECT_NEAR(r[i].dx, 0.05, m == TrackingMethod::kTemplateMatching ? 0.15 : 0.02)
          << to_string(m);
    }
    // The patch gone, the point is found again.
    tracker.track(t::render(image, t::rigid(0.05, 0.05), kNoise, kBits, rng), r);
    EXPECT_FALSE(r[0].lost) << to_string(m);
    EXPECT_EQ(tracker.summary().lost_point_frames, 1) << to_string(m);
  }
  // The picture moves 30 px: the right-hand point's subset leaves the frame.
  TrackingOptions o;
  o.method = TrackingMethod::kTemplateMatching;
  o.search_px = 40;
  PointTracker tracker(ref, {{130, 40}, {60, 40}}, o);
  std::vector<PointResult> r;
  tracker.track(t::render(image, t::rigid(30, 0), kNoise, kBits, rng), r);
  EXPECT_TRUE(r[0].lost) << "dx " << r[0].dx << " quality " << r[0].quality;
  EXPECT_NE(r[0].why, LostReason::kNone);
  EXPECT_FALSE(r[1].lost);
  EXPECT_NEAR(r[1].dx, 30, 0.1);
}

TEST(PointTracking, BadInputIsRefusedWithTheReason) {
  std::mt19937 rng(7);
  const auto image = t::speckle_image(kWidth, kHeight, 0.05, 17);
  const io::Frame ref = t::render(image, {}, kNoise, kBits, rng);
  TrackingOptions o;
  EXPECT_NE(modalab::test::error_message<std::exception>([&] {
              PointTracker(ref, {{5, 40}}, o);
            }).find("point 1 (5, 40): its 21 px subset"),
            std::string::npos);
  io::Frame flat = ref;
  std::fill(flat.pixels.begin(), flat.pixels.end(), 100.0f);
  EXPECT_NE(modalab::test::error_message<std::exception>([&] {
              PointTracker(flat, {{80, 40}}, o);
            }).find("no texture in both directions"),
            std::string::npos);
  // A horizontal stripe pattern: texture in y only.
  io::Frame stripes = ref;
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x)
      stripes.pixels[y * kWidth + x] = 100.0f + 50.0f * std::sin(y * 0.9);
  EXPECT_NE(modalab::test::error_message<std::exception>([&] {
              PointTracker(stripes, {{80, 40}}, o);
            }).find("no texture in both directions"),
            std::string::npos);
  o.subset_px = 20;
  EXPECT_NE(modalab::test::error_message<std::exception>([&] {
              PointTracker(ref, {{80, 40}}, o);
            }).find("subset 20 px: must be odd"),
            std::string::npos);
  o = {};
  o.min_quality = 1.5;
  EXPECT_NE(
      modalab::test::error_message<std::exception>([&] { o.validate(); }).find("min_quality 1.5"),
      std::string::npos);
  EXPECT_NE(modalab::test::error_message<std::exception>([] {
              tracking_method_from_string("dic");
            }).find("'dic': one of lk, sof, ncc"),
            std::string::npos);
  PointTracker tracker(ref, {{80, 40}}, TrackingOptions{});
  io::Frame small = ref;
  small.width = 80;
  small.pixels.resize(80 * kHeight);
  std::vector<PointResult> r;
  EXPECT_NE(modalab::test::error_message<std::exception>([&] {
              tracker.track(small, r);
            }).find("differs from the reference's 160 x 80"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message<std::exception>([] {
              grid_points({10, 10, 5, 20}, 5, 100, 100, 21);
            }).find("needs X0 <= X1"),
            std::string::npos);
  EXPECT_NE(modalab::test::error_message<std::exception>([] {
              grid_points({0, 0, 5, 5}, 5, 100, 100, 21);
            }).find("no point's 21 px subset fits"),
            std::string::npos);
}

TEST(PointTracking, GoodFeaturesAreTrackableCorners) {
  std::mt19937 rng(8);
  const auto image = t::speckle_image(kWidth, kHeight, 0.05, 18);
  const io::Frame ref = t::render(image, {}, kNoise, kBits, rng);
  const auto points = good_features(ref, {0, 0, kWidth - 1.0, kHeight - 1.0}, 12, 21);
  ASSERT_EQ(points.size(), 12u);
  PointTracker tracker(ref, points,
                       TrackingOptions{});  // every one has a subset that fits and texture
  std::vector<PointResult> r;
  tracker.track(t::render(image, t::rigid(0.3, -0.2), kNoise, kBits, rng), r);
  for (const auto& p : r) {
    EXPECT_NEAR(p.dx, 0.3, 0.02);
    EXPECT_NEAR(p.dy, -0.2, 0.02);
  }
}

// A cantilever filmed in free decay: its first two bending modes (clamped-free beam,
// β₁L = 1.8751, β₂L = 4.6941, so f₂/f₁ = 6.267) move a speckled strip vertically; each
// speckle moves with the beam's deflection at its own x. Tracked at 1000 fps and fitted by
// ERA, the frequencies come back within the 0.5 %.
TEST(PointTracking, CantileverModesFromTheTrackedRecording) {
  const int width = 330, height = 60, frames = 1000;
  const double fs = 1000, f1 = 23.0, f2 = f1 * std::pow(4.6941 / 1.8751, 2), zeta = 0.01;
  const double x_clamp = 15, length = 300;
  auto shape = [&](double x, double beta_l) {
    const double xi = std::clamp((x - x_clamp) / length, 0.0, 1.0), b = beta_l * xi;
    const double sigma =
        (std::cosh(beta_l) + std::cos(beta_l)) / (std::sinh(beta_l) + std::sin(beta_l));
    return 0.5 * ((std::cosh(b) - std::cos(b)) - sigma * (std::sinh(b) - std::sin(b)));
  };
  const auto image = t::speckle_image(width, height, 0.05, 19, 5, height - 5);
  std::mt19937 rng(9);
  const io::Frame ref = t::render(image, {}, kNoise, kBits, rng);
  const auto points = grid_points({45, 30, 315, 30}, 30, width, height, 21);
  ASSERT_EQ(points.size(), 10u);
  PointTracker tracker(ref, points, TrackingOptions{});
  io::TimeHistory history;
  history.spec.run_id = "camera-cantilever";
  history.spec.test_kind = "free_decay";
  for (std::size_t i = 0; i < points.size(); ++i) {
    data::ChannelSpec c;
    c.index = static_cast<std::uint32_t>(i);
    c.name = "p" + std::to_string(i + 1) + "+Y";
    c.kind = data::ChannelKind::kDisplacement;
    c.node = static_cast<std::int32_t>(i + 1);
    c.direction = 2;
    c.unit = "px";
    c.sample_rate_hz = fs;
    history.spec.channels.push_back(c);
  }
  history.samples.assign(points.size(), {});
  std::vector<PointResult> r;
  for (int k = 1; k <= frames; ++k) {
    const double time = k / fs;
    const double w1 = 2 * std::numbers::pi * f1, w2 = 2 * std::numbers::pi * f2;
    const double q1 =
        0.8 * std::exp(-zeta * w1 * time) * std::cos(w1 * std::sqrt(1 - zeta * zeta) * time);
    const double q2 =
        0.25 * std::exp(-zeta * w2 * time) * std::cos(w2 * std::sqrt(1 - zeta * zeta) * time);
    auto field = [&](double x, double, double& dx, double& dy) {
      dx = 0;
      dy = q1 * shape(x, 1.8751) + q2 * shape(x, 4.6941);
    };
    tracker.track(t::render(image, field, kNoise, kBits, rng), r);
    for (std::size_t i = 0; i < r.size(); ++i) {
      ASSERT_FALSE(r[i].lost) << "frame " << k << " point " << i;
      history.samples[i].push_back(static_cast<float>(r[i].dy));
    }
  }
  modal::FitOptions options;
  options.method = modal::FitMethod::kEra;
  options.band_hz = {5, 300};
  const modal::FitResult fit = modal::fit_modes(history, options);
  auto nearest = [&](double f) {
    double best = 1e9;
    for (const auto& mode : fit.model.modes)
      best = std::min(best, std::abs(mode.frequency_hz - f) / f);
    return best;
  };
  EXPECT_LE(nearest(f1), 0.005);
  EXPECT_LE(nearest(f2), 0.005);
  std::printf("cantilever: f1 error %.4f %%, f2 error %.4f %%, %zu modes\n", 100 * nearest(f1),
              100 * nearest(f2), fit.model.modes.size());
}

}  // namespace
}  // namespace modalab::core::video
