// Shared by the core/synthesis tests (one file per source file): scratch directories,
// the quartic surface and grids, the reference paddle's ground truth and its components
// with residual flexibility. Header-only, in each test's own anonymous namespace.
#pragma once

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numbers>
#include <random>

#include "core/io/uff.h"
#include "core/modal/uff_modes.h"
#include "core/sim/paddle.h"
#include "core/synthesis/fbs.h"
#include "core/synthesis/joint_stiffness_identification.h"
#include "core/synthesis/spec.h"
#include "core/synthesis/synthesis.h"

using namespace modalab::core;
using namespace modalab::core::synthesis;
using ::testing::HasSubstr;

namespace {

inline std::filesystem::path scratch(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  auto p = std::filesystem::temp_directory_path() / ("modalab_synth_" + std::string(info->name()) +
                                                     "_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p;
}

// A polynomial of total order 4 with fixed coefficients and its exact gradient.
struct Quartic {
  double operator()(double x, double y) const {
    return 0.3 - 1.2 * x + 0.7 * y + 0.5 * x * x - 0.8 * x * y + 0.25 * y * y + 0.9 * x * x * x -
           0.4 * x * y * y + 0.6 * x * x * x * x - 0.35 * x * x * y * y + 0.2 * y * y * y * y;
  }
  double dx(double x, double y) const {
    return -1.2 + x - 0.8 * y + 2.7 * x * x - 0.4 * y * y + 2.4 * x * x * x - 0.7 * x * y * y;
  }
  double dy(double x, double y) const {
    return 0.7 - 0.8 * x + 0.5 * y - 0.8 * x * y - 0.7 * x * x * y + 0.8 * y * y * y;
  }
};

inline std::vector<Eigen::Vector2d> grid(int nx, int ny, double lx, double ly, double x0 = 0,
                                         double y0 = 0) {
  std::vector<Eigen::Vector2d> p;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) p.emplace_back(x0 + lx * i / (nx - 1), y0 + ly * j / (ny - 1));
  return p;
}

const sim::PaddleOptions kPaddle{};

// The paddle's ground truth: every mode of the complete structure up to 60 Hz (well
// above the seventh), noise free.
inline const modal::ModalModel& paddle_truth() {
  static const modal::ModalModel truth = sim::paddle_modes(kPaddle, {0, 1, 2}, {100, 0, 1});
  return truth;
}

// The paddle's components measured to `band_hz`, each with its exact (FE) residual
// flexibility at its hinge points when `with_residual`.
inline std::vector<Component> paddle_components_with_residual(double band_hz, bool with_residual,
                                                              const std::vector<int>& panels = {
                                                                  0, 1, 2}) {
  auto comps = sim::paddle_components(kPaddle, panels, {band_hz, 0, 1});
  if (with_residual)
    for (size_t c = 0; c < comps.size(); ++c)
      comps[c].residual_flexibility = sim::paddle_residual_flexibility(
          kPaddle, panels[c], sim::paddle_hinge_points(kPaddle, panels[c]), band_hz);
  return comps;
}

// Frequency errors (%) of the first seven truth modes.
inline std::vector<double> first_seven_errors(const SynthesisResult& r) {
  const auto rows = compare_with_test(r, paddle_truth());
  std::vector<double> e;
  for (int k = 0; k < 7; ++k) {
    EXPECT_GE(rows[k].synthesis_mode, 0) << rows[k].name << " unpaired";
    EXPECT_GT(rows[k].mac, 0.9) << rows[k].name;
    e.push_back(rows[k].error_percent);
  }
  return e;
}

inline double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

// A spec text from the demo case with one edit applied to its JSON.
inline std::string edited_spec(const std::filesystem::path& spec_file,
                               const std::function<void(nlohmann::json&)>& edit) {
  std::ifstream f(spec_file);
  nlohmann::json j = nlohmann::json::parse(f);
  edit(j);
  return j.dump();
}

}  // namespace
