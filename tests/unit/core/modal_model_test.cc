// core/modal/modal_model.h: MAC, MPC, MPD against their defining cases (identical,
// orthogonal, scaled, real and circular shapes) and the model's JSON form.
#include "core/modal/modal_model.h"

#include <gtest/gtest.h>

#include <complex>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "tests/support/error_message.h"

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
  const Eigen::VectorXcd s =
      modal::normalize_shape((Eigen::VectorXcd(3) << C(0, 2), C(0, -1), C(0, 0.5)).finished());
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

// The modal model as JSON (a stored fit; `modalab reduce --remote`): to_json and back is
// the identity for every field it carries, and a bad document names the mode and the key.
TEST(ModalModelJson, ToJsonAndBackIsTheIdentity) {
  modal::ModalModel m;
  m.method = "polymax";
  m.dofs = {{1, 3}, {2, -1}, {7, 6}};
  for (int r = 0; r < 3; ++r) {
    modal::Mode mode;
    mode.frequency_hz = 10.0 / 3 + 7 * r;
    mode.damping_ratio = 0.01 + 0.001 * r / 3;
    mode.pole = modal::pole_from(mode.frequency_hz, mode.damping_ratio);
    mode.shape = Eigen::VectorXcd::Random(3);
    mode.mass_normalised = r == 0;
    if (r == 1) mode.modal_mass = 0.1 / 3;
    m.modes.push_back(mode);
  }
  const modal::ModalModel back = modal::modal_model_from_json(
      nlohmann::json::parse(modal::modal_model_to_json(m).dump()), "x");
  EXPECT_EQ(back.method, m.method);
  EXPECT_EQ(back.dofs, m.dofs);
  ASSERT_EQ(back.modes.size(), 3u);
  for (size_t r = 0; r < 3; ++r) {
    EXPECT_EQ(back.modes[r].frequency_hz, m.modes[r].frequency_hz);
    EXPECT_EQ(back.modes[r].damping_ratio, m.modes[r].damping_ratio);
    EXPECT_EQ(back.modes[r].pole, m.modes[r].pole);
    EXPECT_EQ(back.modes[r].shape, m.modes[r].shape);
    EXPECT_EQ(back.modes[r].mass_normalised, m.modes[r].mass_normalised);
    EXPECT_EQ(back.modes[r].modal_mass, m.modes[r].modal_mass);
  }
  // Without "pole" it is the pole of the frequency and damping ratio.
  nlohmann::json j = modal::modal_model_to_json(m);
  j["modes"][2].erase("pole");
  const modal::Mode third = modal::modal_model_from_json(j, "x").modes[2];
  EXPECT_NEAR(std::abs(third.pole - m.modes[2].pole), 0, 1e-12 * std::abs(m.modes[2].pole));
}

TEST(ModalModelJsonBadInput, ErrorsNameTheModeAndTheKey) {
  const auto error_of = [](const nlohmann::json& j) {
    return modalab::test::error_message([&] { modal::modal_model_from_json(j, "the fit report"); });
  };
  const nlohmann::json shape =
      nlohmann::json::array({{{"node", 1}, {"direction", 3}, {"re", 1.0}, {"im", 0.0}}});
  const nlohmann::json mode = {{"frequency_hz", 10.0}, {"damping_ratio", 0.01}, {"shape", shape}};
  EXPECT_EQ(error_of(nlohmann::json::object()), "the fit report: 'modes' is missing");
  EXPECT_EQ(error_of({{"modes", nlohmann::json::array()}}),
            "the fit report: 'modes' must be a non-empty array");
  nlohmann::json j = {{"modes", {mode, mode}}};
  j["modes"][1].erase("damping_ratio");
  EXPECT_EQ(error_of(j), "the fit report: modes[1]: 'damping_ratio' is missing");
  j = {{"modes", {mode, mode}}};
  j["modes"][1]["shape"][0]["node"] = 2;
  EXPECT_EQ(error_of(j),
            "the fit report: modes[1] shape[0]: DOF 2:+Z differs from modes[0]'s 1:+Z");
  j = {{"modes", {mode}}};
  j["modes"][0]["modal_mass"] = -1.0;
  EXPECT_EQ(error_of(j), "the fit report: modes[0]: modal_mass -1 kg is not positive");
  j = {{"modes", {mode}}};
  j["modes"][0]["shape"][0]["re"] = "1";
  EXPECT_EQ(error_of(j), "the fit report: modes[0] shape[0]: 're' is not a number");
}
