// Component mode synthesis cost: preparation (surface fits, joint maps) and solution
// (assembly and the dense generalized eigenproblem) for synthetic plate-like components
// measured along Z on a grid: 3 components × 30 modes × 200 nodes, then a chain of 20
// components, then a sweep of the number of components to show how the time scales; then
// the joint identification of the paddle's A + B case (hinges' EIy stated 2x too stiff).
// Prints; never part of the test run.
//   synthesis_bench [modes nodes]   (default 30 200)
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <random>
#include <vector>

#include "bench/bench_args.h"
#include "core/sim/paddle.h"
#include "core/synthesis/joint_stiffness_identification.h"
#include "core/synthesis/synthesis.h"

using namespace modalab::core;
using namespace modalab::core::synthesis;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// A 1 m × 0.8 m component at x offset 1.05·index, `nodes` points on a grid, `modes`
// smooth plate-like shapes (products of sines) with modal masses of a 3 kg panel; the
// first is constrained, the others free with rigid bodies.
Component make_component(int index, int modes, int nodes, std::mt19937& rng) {
  Component c;
  c.name = "P" + std::to_string(index + 1);
  const int nx = std::max(3, static_cast<int>(std::round(std::sqrt(nodes * 1.25))));
  const int ny = std::max(3, (nodes + nx - 1) / nx);
  const double x0 = 1.05 * index;
  std::vector<Eigen::Vector3d> pts;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx && static_cast<int>(pts.size()) < nodes; ++i)
      pts.emplace_back(x0 + 1.0 * i / (nx - 1), -0.4 + 0.8 * j / (ny - 1), 0);
  c.modes.method = "synthetic";
  for (size_t k = 0; k < pts.size(); ++k) {
    const int id = (index + 1) * 10000 + static_cast<int>(k) + 1;
    c.nodes[id] = pts[k];
    c.modes.dofs.push_back({id, 3});
  }
  std::uniform_real_distribution<double> u(0.9, 1.1);
  for (int m = 0; m < modes; ++m) {
    const int p = 1 + m % 5, q = m / 5;
    modal::Mode mode;
    mode.frequency_hz = 10.0 * (p * p + q * q) * u(rng);
    mode.modal_mass = 0.75;
    mode.shape.resize(static_cast<Eigen::Index>(pts.size()));
    for (size_t k = 0; k < pts.size(); ++k)
      mode.shape(static_cast<Eigen::Index>(k)) =
          std::sin(p * std::numbers::pi * (pts[k].x() - x0 + 0.1) / 1.2) *
          std::cos(q * std::numbers::pi * (pts[k].y() + 0.4) / 0.8);
    c.modes.modes.push_back(mode);
  }
  std::sort(c.modes.modes.begin(), c.modes.modes.end(),
            [](const auto& a, const auto& b) { return a.frequency_hz < b.frequency_hz; });
  if (index > 0) {
    c.boundary = Boundary::kFree;
    RigidBodyProperties rb;
    rb.mass_kg = 3;
    rb.center_m = {x0 + 0.5, 0, 0};
    rb.inertia_kg_m2 = Eigen::Vector3d(0.16, 0.25, 0.41).asDiagonal();
    c.rigid_body = rb;
  }
  return c;
}

std::vector<Joint> chain_joints(int components) {
  std::vector<Joint> js;
  for (int i = 0; i + 1 < components; ++i)
    for (double y : {-0.3, 0.3}) {
      Joint j;
      j.name = "J" + std::to_string(js.size() + 1);
      j.a = {"P" + std::to_string(i + 1), {1.05 * i + 1.0, y, 0}};
      j.b = {"P" + std::to_string(i + 2), {1.05 * (i + 1), y, 0}};
      j.beam = BeamProperties{2e6, 20, 200, 20, Eigen::Vector3d::UnitY()};
      js.push_back(j);
    }
  return js;
}

struct Timing {
  double prepare = 0, solve = 0;
  int coordinates = 0;
};

Timing time_case(int components, int modes, int nodes, int reps) {
  std::mt19937 rng(7);
  std::vector<Component> comps;
  for (int i = 0; i < components; ++i) comps.push_back(make_component(i, modes, nodes, rng));
  const auto joints = chain_joints(components);
  Timing t{1e300, 1e300, 0};
  for (int r = 0; r < reps; ++r) {
    auto t0 = std::chrono::steady_clock::now();
    const PreparedSynthesis p = prepare_synthesis(comps, joints);
    t.prepare = std::min(t.prepare, seconds_since(t0));
    t0 = std::chrono::steady_clock::now();
    const SynthesisResult s = solve_synthesis(p, joints);
    t.solve = std::min(t.solve, seconds_since(t0));
    t.coordinates = static_cast<int>(s.coordinates.size());
  }
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  modalab::bench::handle_help(
      argc, argv,
      "bench_synthesis [MODES [NODES]]: component mode synthesis of 3 to 40\n"
      "plate-like components of MODES modes (default 30) measured at NODES\n"
      "nodes (default 200), and the joint identification of the paddle's\n"
      "A + B case (docs/synthesis.md). Never fails.\n");
  const int modes =
      argc > 1 ? modalab::bench::positive_integer("bench_synthesis", "MODES", argv[1]) : 30;
  const int nodes =
      argc > 2 ? modalab::bench::positive_integer("bench_synthesis", "NODES", argv[2]) : 200;
  std::printf("component mode synthesis, %d modes and %d nodes per component (best of 3)\n", modes,
              nodes);
  std::printf("%11s %12s %12s %12s %12s\n", "components", "coordinates", "prepare s", "solve s",
              "total s");
  double previous = 0;
  int previous_n = 0;
  for (int components : {3, 5, 10, 20, 40}) {
    const Timing t = time_case(components, modes, nodes, 3);
    std::printf("%11d %12d %12.4f %12.4f %12.4f", components, t.coordinates, t.prepare, t.solve,
                t.prepare + t.solve);
    if (previous > 0)
      std::printf("   x%.1f time for x%.1f coordinates (slope %.2f in log-log)",
                  (t.prepare + t.solve) / previous, double(t.coordinates) / previous_n,
                  std::log((t.prepare + t.solve) / previous) /
                      std::log(double(t.coordinates) / previous_n));
    std::printf("\n");
    previous = t.prepare + t.solve;
    previous_n = t.coordinates;
  }

  // Joint identification: the paddle's A and B measured to 1000 Hz, the A + B test to 100 Hz
  // (2 % shape noise), EIy of both hinges stated twice too stiff, one factor.
  const sim::PaddleOptions paddle{};
  const auto comps = sim::paddle_components(paddle, {0, 1}, {1000, 0, 1});
  const modal::ModalModel ab_test = sim::paddle_modes(paddle, {0, 1}, {100, 0.02, 2});
  auto hinges = sim::paddle_hinges(paddle, {0, 1});
  for (auto& j : hinges) j.beam->EIy *= 2;
  IdentificationOptions io;
  io.parameters = {{{"J1", "J2"}, "EIy", "hinge EIy"}};
  double best = 1e30;
  IdentificationResult r;
  for (int k = 0; k < 3; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    r = identify_joint_stiffness(comps, hinges, ab_test, io);
    best = std::min(best, seconds_since(t0));
  }
  std::printf(
      "\njoint identification, paddle A + B (%zu coordinates, %d residuals): %.3f s, "
      "%d iterations, EIy %.3f N m^2 (true %.3f), factor %.4f +- %.4f\n",
      r.synthesis.coordinates.size(), r.residuals, best, r.iterations, r.joints[0].beam->EIy,
      paddle.hinge.EIy, r.parameters[0].factor, r.parameters[0].factor_std);
  return 0;
}
