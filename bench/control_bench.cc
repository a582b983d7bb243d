// CARE/LQR of two kinds of model, with the time of every stage of solve_care and the
// residuals (docs/servo.md has the figures):
//   dense N: issue 6's benchmark, m = N/10, A = randn/√N, Q = I, R = I;
//   modal N: a lightly damped structure in modal coordinates (ω_k = k rad/s, ζ = 0.005,
//            blocks [0 1; -ω² -2ζω]), m = 2 random inputs, Q = I, R = I.
// With --peer-dir DIR it also writes each problem (DIR/care-KIND-N.bin: A, B, Q, R) and
// its timing for bench/peers/side_by_side.sh, which runs Octave's care on the same files.
//   bench_control [--peer-dir DIR] [N ...] [--modal N ...]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "bench/bench_args.h"
#include "bench/peer_files.h"
#include "core/control/care.h"

namespace {
using Eigen::MatrixXd;

struct Problem {
  MatrixXd A, B, Q, R;
};

Problem dense_problem(int n) {
  std::mt19937 g(7);
  std::normal_distribution<double> nd;
  const int m = std::max(1, n / 10);
  Problem p;
  p.A.resize(n, n);
  p.B.resize(n, m);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) p.A(i, j) = nd(g) / std::sqrt(double(n));
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < m; ++j) p.B(i, j) = nd(g);
  p.Q = MatrixXd::Identity(n, n);
  p.R = MatrixXd::Identity(m, m);
  return p;
}

Problem modal_problem(int n) {
  std::mt19937 g(8);
  std::normal_distribution<double> nd;
  Problem p;
  p.A = MatrixXd::Zero(n, n);
  for (int k = 0; 2 * k + 1 < n; ++k) {
    const double w = k + 1.0;
    p.A(2 * k, 2 * k + 1) = 1;
    p.A(2 * k + 1, 2 * k) = -w * w;
    p.A(2 * k + 1, 2 * k + 1) = -2 * 0.005 * w;
  }
  if (n % 2) p.A(n - 1, n - 1) = -1;
  p.B.resize(n, 2);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < 2; ++j) p.B(i, j) = nd(g);
  p.Q = MatrixXd::Identity(n, n);
  p.R = MatrixXd::Identity(2, 2);
  return p;
}
}  // namespace

int main(int argc, char** argv) {
  using namespace modalab::core::control;
  modalab::bench::handle_help(
      argc, argv,
      "bench_control [--peer-dir DIR] [N ...] [--modal N ...]: CARE/LQR of dense random\n"
      "systems of N states (default 100 400 1000; m = N/10) and, after --modal, of lightly\n"
      "damped structures in modal coordinates (m = 2); the time of every stage of\n"
      "solve_care and the residuals (docs/servo.md). --peer-dir DIR writes each problem\n"
      "(DIR/care-KIND-N.bin) and its timing (DIR/modalab.tsv) for\n"
      "bench/peers/side_by_side.sh. Never fails.\n");
  std::vector<std::pair<std::string, int>> cases;
  std::string peer_dir;
  bool modal = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--peer-dir" && i + 1 < argc)
      peer_dir = argv[++i];
    else if (a == "--modal")
      modal = true;
    else
      cases.emplace_back(modal ? "modal" : "dense",
                         modalab::bench::positive_integer("bench_control", "N", argv[i]));
  }
  if (cases.empty()) cases = {{"dense", 100}, {"dense", 400}, {"dense", 1000}};
  std::printf("%6s %6s %5s %9s | %8s %8s %9s %6s %9s %6s %10s %8s %8s %9s | %9s %9s %6s\n", "kind",
              "n", "m", "lqr s", "weights", "checks", "m.Newton", "steps", "doubling", "steps",
              "Ham.Schur", "X", "Newton", "eig(A-BK)", "residual", "before", "Newton");
  for (const auto& [kind, n] : cases) {
    const Problem p = kind == "modal" ? modal_problem(n) : dense_problem(n);
    const std::string tag = kind + "-" + std::to_string(n);
    if (!peer_dir.empty())
      modalab::bench::write_matrices(peer_dir + "/care-" + tag + ".bin", {&p.A, &p.B, &p.Q, &p.R});
    // Best of as many calls as Octave gets in bench/peers/care.m.
    const int reps = n <= 100 ? 5 : n <= 400 ? 2 : 1;
    CareResult c;
    for (int r = 0; r < reps; ++r) {
      CareResult t = solve_care(p.A, p.B, p.Q, p.R);
      if (r == 0 || t.seconds.total < c.seconds.total) c = std::move(t);
    }
    const CareResult::Seconds& s = c.seconds;
    std::printf(
        "%6s %6d %5d %9.3f | %8.3f %8.3f %9.3f %6d %9.3f %6d %10.3f %8.3f %8.3f %9.3f | %9.2e "
        "%9.2e %6d%s\n",
        kind.c_str(), n, int(p.B.cols()), s.total, s.weights, s.checks, s.modal_newton,
        c.modal_newton_steps, s.doubling, c.doubling_steps, s.hamiltonian_schur, s.solve_x,
        s.refinement, s.closed_loop_eigenvalues, c.residual, c.schur_residual, c.refinement_steps,
        c.fallback.empty() ? "" : ("  fell back: " + c.fallback).c_str());
    std::fflush(stdout);
    modalab::bench::record_timing(peer_dir, "care " + kind + " " + std::to_string(n), s.total);
  }
  return 0;
}
