// Stabilization diagram and mode selection on constructed pole sweeps whose answer is
// known by construction: three modes that settle as the order grows (with a known
// scatter), plus noise poles that never repeat, plus non-physical poles that the hard
// criteria must reject.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "core/modal/stabilization.h"
#include "tests/support/error_message.h"

namespace modal = modalab::core::modal;
using Cd = std::complex<double>;

namespace {

struct TrueMode {
  double f, z;
  Eigen::VectorXcd shape;
};

std::vector<TrueMode> true_modes() {
  std::vector<TrueMode> m(3);
  m[0] = {12.0, 0.02, (Eigen::VectorXcd(4) << 1, 0.8, 0.5, 0.2).finished()};
  m[1] = {31.0, 0.015, (Eigen::VectorXcd(4) << 1, 0.1, -0.6, -0.9).finished()};
  m[2] = {47.5, 0.01, (Eigen::VectorXcd(4) << 0.6, -1, 0.9, -0.4).finished()};
  return m;
}

// Orders 2..40 step 2. Mode m appears from order 4(m+1) on; its frequency scatters by
// ±0.05 %, damping by ±2 %, the shape by a 1 % perturbation. Each order also has two noise
// poles at random frequencies (5-60 Hz) and random shapes, one pole with negative damping
// and, from order 10, one pole at 90 Hz (outside a 0-60 Hz band) that is perfectly stable.
modal::PoleSweep constructed_sweep(uint64_t seed, bool use_participation = false) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1), fnoise(5, 60);
  const auto modes = true_modes();
  modal::PoleSweep sweep;
  auto add = [&](modal::OrderPoles& o, Cd pole, Eigen::VectorXcd v) {
    modal::PoleEstimate pe;
    pe.pole = pole;
    (use_participation ? pe.participation : pe.shape) = v;
    o.poles.push_back(pe);
  };
  for (int n = 2; n <= 40; n += 2) {
    modal::OrderPoles o;
    o.order = n;
    for (size_t m = 0; m < modes.size(); ++m) {
      if (n < 4 * int(m + 1)) continue;
      Eigen::VectorXcd v = modes[m].shape;
      for (long k = 0; k < v.size(); ++k) v(k) += 0.01 * Cd(u(rng), u(rng));
      add(o, modal::pole_from(modes[m].f * (1 + 5e-4 * u(rng)), modes[m].z * (1 + 0.02 * u(rng))),
          v);
    }
    for (int k = 0; k < 2; ++k) {
      Eigen::VectorXcd v(4);
      for (long c = 0; c < 4; ++c) v(c) = Cd(u(rng), u(rng));
      add(o, modal::pole_from(fnoise(rng), 0.05 + 0.04 * u(rng)), v);
    }
    add(o, Cd(+3.0, 2 * std::numbers::pi * 20), Eigen::VectorXcd::Ones(4));  // unstable: ζ < 0
    if (n >= 10) add(o, modal::pole_from(90, 0.01), Eigen::VectorXcd::Ones(4));
    sweep.push_back(o);
  }
  return sweep;
}

}  // namespace

TEST(Stabilization, StatusesFollowTheCriteria) {
  modal::PoleSweep sweep(3);
  const Eigen::VectorXcd a = (Eigen::VectorXcd(2) << 1, 0.5).finished();
  const Eigen::VectorXcd b = (Eigen::VectorXcd(2) << 1, -0.5).finished();  // MAC 0.36 with a
  for (int k = 0; k < 3; ++k) sweep[size_t(k)].order = 2 * (k + 1);
  sweep[0].poles = {{modal::pole_from(10, 0.02), a, {}}};
  // order 4: same mode; a pole 0.5 % away with 10 % more damping; then different shape.
  sweep[1].poles = {{modal::pole_from(10.0005, 0.0201), a, {}}};
  sweep[2].poles = {{modal::pole_from(10.05, 0.022), a, {}},      // freq only
                    {modal::pole_from(10.0004, 0.02005), b, {}},  // freq+damping, shape differs
                    {modal::pole_from(10.0001, 0.02002), a, {}},  // all
                    {modal::pole_from(30, 0.02), a, {}}};         // new
  modal::StabilizationOptions o;
  const auto d = modal::stabilization_diagram(sweep, o);
  ASSERT_EQ(d.poles.size(), 6u);
  EXPECT_EQ(d.poles[0].status, modal::PoleStatus::kNew);
  EXPECT_EQ(d.poles[1].status, modal::PoleStatus::kStable);
  EXPECT_EQ(d.poles[2].status, modal::PoleStatus::kStableFrequency);
  EXPECT_EQ(d.poles[3].status, modal::PoleStatus::kStableFrequencyDamping);
  EXPECT_EQ(d.poles[4].status, modal::PoleStatus::kStable);
  EXPECT_EQ(d.poles[5].status, modal::PoleStatus::kNew);
  EXPECT_EQ(d.orders, (std::vector<int>{2, 4, 6}));
  EXPECT_NEAR(d.poles[5].frequency_hz, 30, 1e-12);
  EXPECT_NEAR(d.poles[5].damping_ratio, 0.02, 1e-14);
  EXPECT_STREQ(modal::to_string(d.poles[3].status), "stable frequency+damping");
  // Looking two orders back the 10.05 Hz pole is still only frequency-stable (its
  // damping differs by 10 % from both), the other statuses unchanged.
  o.previous_orders = 2;
  const auto d2 = modal::stabilization_diagram(sweep, o);
  for (size_t k = 0; k < d.poles.size(); ++k) EXPECT_EQ(d2.poles[k].status, d.poles[k].status) << k;
}

TEST(Stabilization, HardCriteriaRejectNonPhysicalPoles) {
  modal::PoleSweep sweep(1);
  sweep[0].order = 8;
  const Eigen::VectorXcd real = (Eigen::VectorXcd(3) << 1, -0.5, 0.2).finished();
  const Eigen::VectorXcd complex =
      (Eigen::VectorXcd(3) << Cd(1, 0), Cd(0, 1), Cd(-0.7, -0.7)).finished();
  sweep[0].poles = {{Cd(1.0, 60.0), real, {}},                  // negative damping
                    {modal::pole_from(10, 0.3), real, {}},      // ζ above 0.2
                    {modal::pole_from(20, 0.02), complex, {}},  // MPC low
                    {modal::pole_from(300, 0.02), real, {}},    // out of band
                    {modal::pole_from(40, 0.02), real, {}}};    // physical
  modal::StabilizationOptions o;
  o.band_max_hz = 200;
  o.mpc_min = 0.7;
  const auto d = modal::stabilization_diagram(sweep, o, 1000);
  EXPECT_EQ(d.poles[0].rejected_by, "damping");
  EXPECT_EQ(d.poles[1].rejected_by, "damping");
  EXPECT_EQ(d.poles[2].rejected_by, "mpc");
  EXPECT_EQ(d.poles[3].rejected_by, "band");
  EXPECT_TRUE(d.poles[4].physical);
  EXPECT_NEAR(d.poles[4].mpc, 1, 1e-12);
  o.mpc_min = 0;
  o.mpd_max_deg = 10;
  EXPECT_EQ(modal::stabilization_diagram(sweep, o, 1000).poles[2].rejected_by, "mpd");
}

TEST(Stabilization, AutomaticSelectionFindsEveryModeAndNoSpuriousOne) {
  for (bool participation : {false, true}) {
    const auto sweep = constructed_sweep(42, participation);
    modal::StabilizationOptions so;
    so.band_max_hz = 60;
    modal::SelectionOptions sel;
    sel.method = "test";
    sel.dofs = {{1, 3}, {2, 3}, {3, 3}, {4, 3}};
    const auto r = modal::select_modes(sweep, so, sel, 200);
    const auto modes = true_modes();
    ASSERT_EQ(r.model.modes.size(), 3u) << "participation " << participation;
    EXPECT_EQ(r.model.method, "test");
    EXPECT_EQ(r.model.dofs.size(), 4u);
    for (size_t m = 0; m < 3; ++m) {
      const auto& mode = r.model.modes[m];
      // Within the constructed scatter (±0.05 %, ±2 %).
      EXPECT_LT(std::abs(mode.frequency_hz - modes[m].f) / modes[m].f, 5e-4);
      EXPECT_LT(std::abs(mode.damping_ratio - modes[m].z) / modes[m].z, 0.02);
      const Eigen::VectorXcd& v = participation ? mode.participation : mode.shape;
      EXPECT_GT(modal::mac(v, modes[m].shape), 0.99);
      // Mode m appears at orders 4(m+1)..40 (19-2m poles), the first one "new": 18-2m stable.
      EXPECT_EQ(mode.cluster_size, 18 - 2 * int(m)) << m;
      // Spread of a uniform ±a scatter: a/√3.
      EXPECT_NEAR(mode.frequency_std_hz, modes[m].f * 5e-4 / std::sqrt(3.0),
                  0.5 * modes[m].f * 5e-4 / std::sqrt(3.0));
      EXPECT_NEAR(mode.damping_std, modes[m].z * 0.02 / std::sqrt(3.0),
                  0.5 * modes[m].z * 0.02 / std::sqrt(3.0));
      EXPECT_GT(mode.mpc, participation ? 0.0 : 0.99);
    }
    // Exactly one selected pole per mode in the diagram; the 90 Hz pole out of band.
    int selected = 0;
    for (const auto& p : r.diagram.poles) {
      selected += p.selected;
      if (std::abs(p.frequency_hz - 90) < 1e-9) {
        EXPECT_EQ(p.rejected_by, "band");
      }
    }
    EXPECT_EQ(selected, 3);
    EXPECT_EQ(r.diagram.band_hz[1], 60);
  }
}

TEST(Stabilization, ManualSelectionTakesTheHighestOrderStablePole) {
  const auto sweep = constructed_sweep(7);
  modal::StabilizationOptions so;
  so.band_max_hz = 60;
  const auto d = modal::stabilization_diagram(sweep, so);
  const auto model = modal::select_modes_at(sweep, d, {47, 12.1});
  ASSERT_EQ(model.modes.size(), 2u);
  EXPECT_NEAR(model.modes[0].frequency_hz, 12, 12 * 5e-4);
  EXPECT_NEAR(model.modes[1].frequency_hz, 47.5, 47.5 * 5e-4);
  // It is the pole of the highest order (40, the last one) for that mode.
  const auto& last = sweep.back().poles;
  bool found = false;
  for (const auto& p : last) found |= p.pole == model.modes[1].pole;
  EXPECT_TRUE(found);
  EXPECT_EQ(model.modes[0].cluster_size, 0);
  EXPECT_THROW(modal::select_modes_at(sweep, d, {80}), std::invalid_argument);
  EXPECT_THROW(modal::select_modes_at(sweep, d, {-1}), std::invalid_argument);
}

TEST(Stabilization, BadOptionsThrowNamingTheField) {
  auto message = [](auto&& call) { return modalab::test::error_message([&] { call(); }); };
  modal::StabilizationOptions o;
  o.band_max_hz = 600;
  EXPECT_NE(message([&] { o.validate(1024); }).find("exceeds Nyquist 512"), std::string::npos);
  EXPECT_NO_THROW(o.validate(2048));
  o.band_max_hz = 100;
  o.frequency_tolerance = 0;
  EXPECT_NE(message([&] { o.validate(); }).find("frequency_tolerance"), std::string::npos);
  o.frequency_tolerance = 0.01;
  o.damping_min = 0.3;
  EXPECT_NE(message([&] { o.validate(); }).find("damping_min"), std::string::npos);
  modal::SelectionOptions s;
  s.min_cluster_fraction = 1.5;
  EXPECT_NE(message([&] { s.validate(); }).find("min_cluster_fraction"), std::string::npos);
  EXPECT_NE(message([&] { modal::select_modes({}, {}, {}); }).find("empty"), std::string::npos);
  modal::PoleSweep descending(2);
  descending[0].order = 4;
  descending[1].order = 2;
  EXPECT_NE(message([&] { modal::stabilization_diagram(descending, {}); }).find("ascend"),
            std::string::npos);
}
