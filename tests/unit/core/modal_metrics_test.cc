// MAC, MPC, MPD against their defining cases: identical, orthogonal, scaled, real and
// circular shapes.
#include <gtest/gtest.h>

#include <complex>

#include "core/modal/modal_model.h"

namespace modal = modalab::core::modal;
using C = std::complex<double>;

TEST(ModalMetrics, MacIsOneForScaledCopiesAndZeroForOrthogonalShapes) {
  Eigen::VectorXcd a(3), b(3);
  a << C(1, 0), C(2, 0.5), C(-1, 0.1);
  b = a * C(-3.0, 2.0);  // any complex scale
  EXPECT_NEAR(modal::mac(a, b), 1.0, 1e-15);
  Eigen::VectorXcd x(2), y(2);
  x << 1, 1;
  y << 1, -1;
  EXPECT_NEAR(modal::mac(x, y), 0.0, 1e-15);
  Eigen::MatrixXcd m(2, 2);
  m.col(0) = x;
  m.col(1) = y;
  const Eigen::MatrixXd am = modal::auto_mac(m);
  EXPECT_NEAR(am(0, 0), 1, 1e-15);
  EXPECT_NEAR(am(1, 1), 1, 1e-15);
  EXPECT_NEAR(am(0, 1), 0, 1e-15);
  // cos²(45°) between (1,0) and (1,1)
  Eigen::VectorXcd e(2);
  e << 1, 0;
  EXPECT_NEAR(modal::mac(e, x), 0.5, 1e-15);
}

TEST(ModalMetrics, MpcAndMpdSeparateRealFromCircularShapes) {
  Eigen::VectorXcd real(4);
  real << 1, -0.5, 0.25, 2;
  const Eigen::VectorXcd rotated = real * std::polar(1.0, 0.7);  // still monophase
  EXPECT_NEAR(modal::mpc(rotated), 1.0, 1e-12);
  EXPECT_NEAR(modal::mpd(rotated), 0.0, 1e-6);
  Eigen::VectorXcd circular(2);
  circular << C(1, 0), C(0, 1);  // 90° apart, equal magnitude
  EXPECT_NEAR(modal::mpc(circular), 0.0, 1e-12);
  EXPECT_NEAR(modal::mpd(circular), 45.0, 1e-9);
}

TEST(ModalMetrics, PoleRoundTripsFrequencyAndDamping) {
  const C p = modal::pole_from(12.5, 0.02);
  EXPECT_NEAR(modal::natural_frequency_hz(p), 12.5, 1e-12);
  EXPECT_NEAR(modal::damping_ratio(p), 0.02, 1e-15);
  const Eigen::VectorXcd s = modal::normalize_shape((Eigen::VectorXcd(3) << C(0, 2), C(0, -1), C(0, 0.5)).finished());
  EXPECT_NEAR(std::abs(s(0) - C(1, 0)), 0, 1e-15);
}

TEST(ModalMetrics, BadInputThrows) {
  Eigen::VectorXcd a(2), z = Eigen::VectorXcd::Zero(2), b(3);
  a << 1, 2;
  b << 1, 2, 3;
  EXPECT_THROW(modal::mac(a, b), std::invalid_argument);
  EXPECT_THROW(modal::mac(a, z), std::invalid_argument);
  EXPECT_THROW(modal::mpc(z), std::invalid_argument);
  EXPECT_THROW(modal::pole_from(10, 1.5), std::invalid_argument);
}
