// Grey-box identification of the traction-drive joint from a simulated joint run (the
// rig "traction-drive", 2048 Hz), docs/servo.md "Identification from a joint test": the
// runtime of identify_traction_drive for a run of S seconds at each noise level, started
// 30 % off (both flexible frequencies off too), and how far each parameter came out.
// Prints figures only.
//   bench_identification [seconds]     (default 10)
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "bench/bench_args.h"
#include "core/control/traction_drive_identification.h"
#include "core/sim/rig.h"

using namespace modalab::core;

int main(int argc, char** argv) {
  modalab::bench::handle_help(
      argc, argv,
      "bench_identification [SECONDS]: grey-box identification of the traction-drive joint\n"
      "from a simulated run of SECONDS (default 10) at 0, 1 and 2 % noise, started 30 % off;\n"
      "prints the time and the worst parameter errors (docs/servo.md). Never fails.\n");
  const double seconds =
      argc > 1 ? modalab::bench::positive_number("bench_identification", "SECONDS", argv[1]) : 10.0;
  const control::TractionDriveEquivalent truth = control::equivalent_parameters({});
  const control::TractionDriveEquivalent start = control::offset_start(truth, 0.3);
  std::printf("%8s %8s %10s %7s %11s %12s %12s\n", "noise %", "seconds", "ident s", "rounds",
              "iterations", "worst J/K %", "worst b %");
  for (double noise : {0.0, 1.0, 2.0}) {
    sim::RigOptions ro;
    ro.noise_percent = noise;
    const control::JointTestData d = control::joint_test_data(
        sim::record_time_history(*sim::make_rig("traction-drive", ro), seconds));
    control::JointIdentificationOptions o;
    o.start = start;
    const auto t0 = std::chrono::steady_clock::now();
    const control::JointIdentificationResult r = control::identify_traction_drive(d, o);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const control::TractionDriveEquivalent& e = r.parameters;
    auto pct = [](double a, double b) { return 100 * std::abs(a / b - 1); };
    const double stiff = std::max({pct(e.J1eq, truth.J1eq), pct(e.Jroll, truth.Jroll),
                                   pct(e.Jpitch, truth.Jpitch), pct(e.K, truth.K)});
    const double damp =
        std::max({pct(e.b1eq, truth.b1eq), pct(e.broll, truth.broll), pct(e.bpitch, truth.bpitch)});
    std::printf("%8.1f %8.1f %10.3f %7d %11d %12.3f %12.3f\n", noise, seconds, s, r.summary.rounds,
                r.summary.iterations, stiff, damp);
    std::fflush(stdout);
  }
  return 0;
}
