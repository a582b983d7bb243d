// Mode-shape magnification: the frame it makes shows the prescribed displacement at the
// points (measured by tracking it against the reference), moves with the phase, leaves
// the far background, and refuses bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/video/magnify.h"
#include "tests/unit/core/video_test_util.h"

namespace modalab::core::video {
namespace {
namespace t = modalab::test;

TEST(ModeMagnifier, TheWarpedFrameShowsTheShapeAtThePoints) {
  std::mt19937 rng(1);
  const auto image = t::speckle_image(300, 120, 0.05, 31);
  const io::Frame ref = t::render(image, {}, 0, 0, rng);
  // A beam's first bending shape along y = 60, in px at its largest: 3 px at the tip.
  std::vector<ImagePoint> points;
  std::vector<std::array<std::complex<double>, 2>> shape;
  for (int k = 0; k < 8; ++k) {
    const double x = 40 + 30 * k, s = std::pow((x - 20) / 250.0, 2);
    points.push_back({x, 60});
    shape.push_back({std::complex<double>(0.2 * s, 0), std::complex<double>(3 * s, 0)});
  }
  const ModeMagnifier magnifier(ref, points, shape);
  TrackingOptions o;
  o.search_px = 8;
  for (double phase : {0.0, std::numbers::pi / 3, std::numbers::pi}) {
    const io::Frame f = magnifier.frame(phase);
    PointTracker tracker(ref, points, o);
    std::vector<PointResult> r;
    tracker.track(f, r);
    for (std::size_t k = 0; k < points.size(); ++k) {
      ASSERT_FALSE(r[k].lost) << k;
      // The field is smooth but not exactly the point's value across its 21 px subset
      // (interpolated between points 30 px apart): a few hundredths of a pixel.
      EXPECT_NEAR(r[k].dx, (shape[k][0] * std::polar(1.0, phase)).real(), 0.05)
          << "point " << k << " phase " << phase;
      EXPECT_NEAR(r[k].dy, (shape[k][1] * std::polar(1.0, phase)).real(), 0.05)
          << "point " << k << " phase " << phase;
    }
  }
  // A quarter period: no displacement at all, the reference itself (to interpolation).
  const io::Frame rest = magnifier.frame(std::numbers::pi / 2);
  double worst = 0;
  for (std::size_t i = 0; i < rest.pixels.size(); ++i)
    worst = std::max(worst, double(std::abs(rest.pixels[i] - ref.pixels[i])));
  EXPECT_LT(worst, 1.0);  // counts, of a pattern spanning ~1500
  // Far from every point (the top-left corner, ~75 px away) the background stays.
  const io::Frame moved = magnifier.frame(0);
  EXPECT_NEAR(moved.at(2, 2), ref.at(2, 2), 2.0);
}

TEST(ModeMagnifier, BadInputIsRefused) {
  io::Frame empty;
  EXPECT_NE(modalab::test::error_message<std::exception>([&] {
              ModeMagnifier(empty, {{1, 1}}, {{0.0, 0.0}});
            }).find("reference frame is empty"),
            std::string::npos);
  std::mt19937 rng(2);
  const io::Frame ref = t::render(t::speckle_image(40, 40, 0.05, 3), {}, 0, 0, rng);
  EXPECT_NE(modalab::test::error_message<std::exception>([&] {
              ModeMagnifier(ref, {{10, 10}, {20, 20}}, {{0.0, 0.0}});
            }).find("2 points and 1 shape values"),
            std::string::npos);
}

}  // namespace
}  // namespace modalab::core::video
