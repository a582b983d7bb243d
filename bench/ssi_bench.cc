// SSI-COV end to end on one thread: 16 channels × 360 000 samples, 40 block rows, orders
// 2..100 step 2, then the stabilization diagram and automatic selection. Prints the time
// of every stage, the ratio to pyOMA2's figure for the same case (2.3-14 s, the peer's
// number from the brief), and how the time scales with channels, samples and order.
// Single thread: the program re-executes itself with OPENBLAS_NUM_THREADS=1 (OpenBLAS
// reads it when it loads, so setting it later would be too late).
//
//   bench_ssi [--quick]      (--quick: the main case only)
#include <time.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>

#include "bench/bench_args.h"
#include "core/control/state_space.h"
#include "core/modal/ssi_cov.h"
#include "core/modal/stabilization.h"

namespace modal = modalab::core::modal;
namespace control = modalab::core::control;

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// A chain of `n` masses (1 kg + 5 %/mass, 400 kN/m springs, 8 N·s/m dashpots, one extra
// dashpot at the free end), white forces at every mass, accelerations out: 16 channels
// give 16 modes between ~10 and ~200 Hz at fs = 1024 Hz.
control::StateSpace chain_model(int n, double fs) {
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n, n), K = M, C = M;
  for (int i = 0; i < n; ++i) {
    M(i, i) = 1 + 0.05 * i;
    const double k = 4e5 * (1 + 0.03 * i), c = 8;
    K(i, i) += k;
    C(i, i) += c;
    if (i > 0) {
      K(i - 1, i - 1) += k;
      K(i - 1, i) -= k;
      K(i, i - 1) -= k;
      C(i - 1, i - 1) += c;
      C(i - 1, i) -= c;
      C(i, i - 1) -= c;
    }
  }
  C(n - 1, n - 1) += 20;
  const Eigen::MatrixXd Minv = M.inverse();
  control::StateSpace s;
  s.A = Eigen::MatrixXd::Zero(2 * n, 2 * n);
  s.A.topRightCorner(n, n).setIdentity();
  s.A.bottomLeftCorner(n, n) = -Minv * K;
  s.A.bottomRightCorner(n, n) = -Minv * C;
  s.B = Eigen::MatrixXd::Zero(2 * n, n);
  s.B.bottomRows(n) = Minv;
  s.C = s.A.bottomRows(n);
  s.D = Minv;
  return control::discretize_zoh(s, 1 / fs);
}

Eigen::MatrixXf simulate(const control::StateSpace& d, long samples, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(d.n()), u(d.m()), y(d.p());
  Eigen::MatrixXf out(samples, d.p());
  for (long t = -4000; t < samples; ++t) {
    for (long j = 0; j < d.m(); ++j) u(j) = g(rng);
    if (t >= 0) {
      y.noalias() = d.C * x;
      y.noalias() += d.D * u;
      for (long c = 0; c < d.p(); ++c)
        out(t, c) = float(y(c) + 0.05 * g(rng));  // a little sensor noise
    }
    x = d.A * x + d.B * u;
  }
  return out;
}

// CPU time of the process: on this shared 2-core machine other builds take the cores, so
// wall-clock stages are inflated by the load; CPU time is what the work itself costs.
double cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

struct Run {
  modal::SsiCovResult ssi;
  double stabilization_s = 0, total_s = 0, total_cpu_s = 0;
  size_t modes = 0;
};

Run run(const Eigen::MatrixXf& y, double fs, int block_rows, int max_order) {
  Run r;
  modal::SsiCovOptions o;
  o.block_rows = block_rows;
  o.min_order = 2;
  o.max_order = max_order;
  o.order_step = 2;
  const auto t0 = Clock::now();
  const double c0 = cpu_seconds();
  r.ssi = modal::ssi_cov(y, fs, o);
  const auto t1 = Clock::now();
  modal::StabilizationOptions so;
  so.band_max_hz = 0.45 * fs;
  const auto sel = modal::select_modes(r.ssi.sweep, so, {}, fs);
  r.stabilization_s = since(t1);
  r.total_s = since(t0);
  r.total_cpu_s = cpu_seconds() - c0;
  r.modes = sel.model.modes.size();
  return r;
}

void print_row(const char* label, const Run& r) {
  const auto& s = r.ssi.seconds;
  std::printf("%-28s %8.3f %8.3f %8.3f %8.3f %8.3f | %8.3f s  cpu %6.3f s  %3zu modes\n", label,
              s.correlations, s.toeplitz, s.svd, s.orders, r.stabilization_s, r.total_s,
              r.total_cpu_s, r.modes);
}

}  // namespace

int main(int argc, char** argv) {
  modalab::bench::handle_help(
      argc, argv,
      "bench_ssi [--quick]: SSI-COV end to end on one thread, 16 channels x\n"
      "360 000 samples, 40 block rows, orders 2..100, then stabilization and\n"
      "selection; --quick: the main case only. Never fails.\n");
  const char* threads = std::getenv("OPENBLAS_NUM_THREADS");
  if (!threads || std::strcmp(threads, "1") != 0) {
    setenv("OPENBLAS_NUM_THREADS", "1", 1);
    execv("/proc/self/exe", argv);
    std::perror("bench_ssi: re-exec with OPENBLAS_NUM_THREADS=1 failed, running as is");
  }
  const bool quick = argc > 1 && std::string(argv[1]) == "--quick";
  const double fs = 1024;
  std::printf("SSI-COV end to end, single thread (OPENBLAS_NUM_THREADS=%s)\n",
              std::getenv("OPENBLAS_NUM_THREADS"));
  const auto ts = Clock::now();
  const Eigen::MatrixXf y = simulate(chain_model(16, fs), 360000, 1);
  std::printf("(simulating 16 channels × 360000 samples took %.2f s, not counted)\n\n", since(ts));
  std::printf("%-28s %8s %8s %8s %8s %8s | %8s\n", "case", "corr", "toeplitz", "svd", "orders",
              "stab", "total");

  Run best;
  for (int rep = 0; rep < 3; ++rep) {  // best of 3: the machine is shared
    Run r = run(y, fs, 40, 100);
    if (rep == 0 || r.total_s < best.total_s) best = r;
  }
  print_row("16 ch, 360000, i=40, n<=100", best);
  std::printf(
      "  goal 0.5 s: wall %s, cpu %s; pyOMA2 2.3-14 s for this case: %.0f-%.0f× faster (wall)\n",
      best.total_s < 0.5 ? "met" : "NOT met", best.total_cpu_s < 0.5 ? "met" : "NOT met",
      2.3 / best.total_s, 14 / best.total_s);
  std::printf(
      "  load average now: see uptime; wall figures include waiting for the shared cores\n");
  std::printf("  Toeplitz %ld×%ld, numerical rank %d, %zu orders\n\n", long(16 * 40), long(16 * 40),
              best.ssi.numerical_rank, best.ssi.sweep.size());
  if (quick) return 0;

  std::printf("scaling with channels (360000 samples, i=40, n<=100):\n");
  for (int p : {4, 8}) {
    const Eigen::MatrixXf yp = y.leftCols(p);
    const std::string label = std::to_string(p) + " ch";
    print_row(label.c_str(), run(yp, fs, 40, std::min(100, 40 * p - p)));
  }
  std::printf("scaling with samples (16 ch, i=40, n<=100):\n");
  for (long n : {90000L, 180000L}) {
    const Eigen::MatrixXf yn = y.topRows(n);
    const std::string label = std::to_string(n) + " samples";
    print_row(label.c_str(), run(yn, fs, 40, 100));
  }
  std::printf("scaling with order (16 ch, 360000 samples, i=40):\n");
  for (int n : {40, 60, 160}) {
    const std::string label = "n<=" + std::to_string(n);
    print_row(label.c_str(), run(y, fs, 40, n));
  }
  std::printf("scaling with block rows (16 ch, 360000 samples, n<=100):\n");
  for (int i : {20, 60}) {
    const std::string label = "i=" + std::to_string(i);
    print_row(label.c_str(), run(y, fs, i, 100));
  }
  return 0;
}
