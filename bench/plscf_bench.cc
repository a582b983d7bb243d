// pLSCF (PolyMAX) end to end: weighted sums, reduced normal equations, denominators of all
// orders, roots and participation factors. The reference case is sdypy-EMA's LSCF with
// pol_order_high = 120 (polynomial orders 2, 4, ..., 240: 120 orders) on 50 FRFs
// (50 outputs × 1 reference) of 10 000 lines: about 4.5 s on the project machine. The
// order parameter printed is the polynomial order n of the matrix denominator; the
// companion matrix of an order is n·m square (m references). Prints; never part of the
// test run. Run single-threaded: OPENBLAS_NUM_THREADS=1 (Eigen itself is single-threaded).
//   plscf_bench [repeats]    (default 3: the best of three runs is printed)
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <random>
#include <vector>

#include "bench/bench_args.h"
#include "core/modal/plscf.h"

namespace modal = modalab::core::modal;
namespace signal = modalab::core::signal;
using cd = std::complex<double>;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Accelerance FRFs of 40 modes (10-950 Hz, ζ 0.3-2 %, complex shapes) at `outputs`
// outputs and `inputs` references, 1 % multiplicative noise, on `lines` lines up to 1 kHz.
signal::FrfSet synthetic(int outputs, int inputs, int lines, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u(0, 1);
  const int modes = 40;
  std::vector<cd> poles;
  Eigen::MatrixXcd psi(outputs, modes), part(inputs, modes);
  for (int r = 0; r < modes; ++r) {
    const double f = 10 + 940.0 * (r + 0.3 * u(rng)) / modes, zeta = 0.003 + 0.017 * u(rng);
    poles.push_back(modal::pole_from(f, zeta));
    for (int o = 0; o < outputs; ++o) psi(o, r) = cd(g(rng), 0.1 * g(rng));
    for (int i = 0; i < inputs; ++i) part(i, r) = cd(g(rng), 0.1 * g(rng));
  }
  signal::FrfSet frf;
  frf.frequency_hz = Eigen::VectorXd::LinSpaced(lines, 1000.0 / lines, 1000.0);
  for (int o = 0; o < outputs; ++o) frf.outputs.push_back({o + 1, 3});
  for (int i = 0; i < inputs; ++i) frf.inputs.push_back({1000 + i, 3});
  frf.type = signal::FrfType::kAccelerance;
  frf.data = Eigen::MatrixXcd::Zero(lines, outputs * inputs);
  for (int k = 0; k < lines; ++k) {
    const cd jw(0, 2 * std::numbers::pi * frf.frequency_hz(k));
    for (int r = 0; r < modes; ++r) {
      const cd a = jw * jw / (jw - poles[r]), b = jw * jw / (jw - std::conj(poles[r]));
      for (int i = 0; i < inputs; ++i)
        for (int o = 0; o < outputs; ++o) {
          const cd res = psi(o, r) * part(i, r);
          frf.data(k, o + outputs * i) += a * res + b * std::conj(res);
        }
    }
  }
  for (Eigen::Index c = 0; c < frf.data.cols(); ++c)
    for (int k = 0; k < lines; ++k)
      frf.data(k, c) *= 1.0 + 0.01 * cd(g(rng), g(rng)) / std::sqrt(2.0);
  return frf;
}

struct Run {
  modal::PlscfResult result;
  double total = 0;
};

Run best_of(const signal::FrfSet& frf, const modal::PlscfOptions& o, int repeats) {
  Run best;
  best.total = 1e300;
  for (int i = 0; i < repeats; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    auto r = modal::plscf(frf, o);
    const double t = seconds_since(t0);
    if (t < best.total) best = {std::move(r), t};
  }
  return best;
}

void print_row(const char* label, const signal::FrfSet& frf, const modal::PlscfOptions& o,
               int repeats) {
  const Run r = best_of(frf, o, repeats);
  size_t poles = 0;
  for (const auto& op : r.result.sweep) poles += op.poles.size();
  std::printf("%-22s %6d %5zu %4zu %6d %4d-%-3d/%d %8.3f %8.3f %8.3f %8.3f %8.3f %8zu %5d\n", label,
              int(frf.lines()), frf.outputs.size(), frf.inputs.size(), o.max_order, o.min_order,
              o.max_order, o.order_step, r.result.seconds.sums, r.result.seconds.reduction,
              r.result.seconds.denominators, r.result.seconds.poles, r.total, poles,
              r.result.companion_orders);
}

}  // namespace

int main(int argc, char** argv) {
  modalab::bench::handle_help(
      argc, argv,
      "bench_plscf [REPEATS]: pLSCF (PolyMAX) end to end on 50 FRFs x 10 000\n"
      "lines, orders 2..240, best of REPEATS (default 3), per stage, and the\n"
      "ratio to sdypy-EMA (docs/benchmarks.md). Never fails.\n");
  const int repeats =
      argc > 1 ? modalab::bench::positive_integer("bench_plscf", "REPEATS", argv[1]) : 3;
  const char* threads = std::getenv("OPENBLAS_NUM_THREADS");
  std::printf("pLSCF bench (OPENBLAS_NUM_THREADS=%s; best of %d)\n", threads ? threads : "unset",
              repeats);
  std::printf(
      "order = polynomial order n of the denominator; companion n*m; orders min-max/step\n");
  std::printf("%-22s %6s %5s %4s %6s %-10s %8s %8s %8s %8s %8s %8s %5s\n", "case", "lines", "outs",
              "refs", "n_max", "orders", "sums_s", "reduce_s", "denom_s", "poles_s", "total_s",
              "poles", "comp");
  modal::PlscfOptions o;
  o.min_order = 2;
  o.max_order = 240;
  o.order_step = 2;

  const auto ref = synthetic(50, 1, 10000);
  const Run main_run = best_of(ref, o, repeats);
  print_row("reference 50x1", ref, o, repeats);
  std::printf("  -> %.3f s end to end; goal 0.45 s; sdypy-EMA ~4.5 s: %.1fx faster\n",
              main_run.total, 4.5 / main_run.total);
  std::printf(
      "  numerics: R condition %.3g, rank %d of %d, M condition estimate %.3g, "
      "min-norm orders %zu\n",
      main_run.result.numerator_condition, main_run.result.numerator_rank,
      main_run.result.numerator_order + 1, main_run.result.reduced_condition_estimate,
      main_run.result.minimum_norm_orders.size());

  std::printf("scaling with lines (50x1, n 2-240/2):\n");
  for (int lines : {2500, 5000, 20000}) print_row("  lines", synthetic(50, 1, lines), o, repeats);
  std::printf("scaling with FRFs (10000 lines, n 2-240/2):\n");
  for (int outs : {10, 25, 100}) print_row("  outputs", synthetic(outs, 1, 10000), o, repeats);
  std::printf("scaling with order (50x1, 10000 lines, step 2):\n");
  for (int n : {60, 120}) {
    modal::PlscfOptions on = o;
    on.max_order = n;
    print_row("  max order", ref, on, repeats);
  }
  {
    modal::PlscfOptions every = o;
    every.min_order = 1;
    every.order_step = 1;
    print_row("  every order 1-240", ref, every, repeats);
  }
  std::printf("polyreference (companion n*m up to 240):\n");
  {
    const auto two = synthetic(25, 2, 10000);
    modal::PlscfOptions o2 = o;
    o2.max_order = 120;
    o2.min_order = 1;
    o2.order_step = 1;
    print_row("  25x2 n 1-120/1", two, o2, repeats);
    o2.order_step = 2;
    o2.min_order = 2;
    print_row("  25x2 n 2-120/2", two, o2, repeats);
    const auto three = synthetic(16, 3, 10000);
    modal::PlscfOptions o3 = o;
    o3.max_order = 80;
    o3.min_order = 2;
    print_row("  16x3 n 2-80/2", three, o3, repeats);
  }
  return 0;
}
