// Hankel singular values and balanced truncation to order 20 of lightly damped modal
// systems (ζ = 0.005, ω_k = k rad/s, 2 inputs, 2 outputs), in modal coordinates and
// rotated (fully dense A): wall-clock figures, every stage, and the LAPACK floor (the
// Schur form plus the singular values of Loᵀ·Lc). Prints; never part of the test run.
// With --peer-dir DIR it also writes each model and its timings for
// bench/peers/side_by_side.sh, which times GNU Octave on the same files.
//   bench_reduction [--peer-dir DIR] [--modal-only] [N ...]    (default 100 400 1000)
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "bench/bench_args.h"
#include "bench/peer_files.h"
#include "core/reduction/balanced.h"

using namespace modalab::core::reduction;

namespace {
// n/2 modes ω_k = k rad/s in [q; q̇] form, random B, C, then a random orthogonal
// similarity: A is dense (the Schur form has to be computed for real).
StateSpace dense_modal(int n, double zeta, unsigned seed, bool rotate) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  StateSpace s;
  s.A = Matrix::Zero(n, n);
  for (int k = 0; k < n / 2; ++k) {
    const double w = k + 1.0;
    s.A(2 * k, 2 * k + 1) = 1;
    s.A(2 * k + 1, 2 * k) = -w * w;
    s.A(2 * k + 1, 2 * k + 1) = -2 * zeta * w;
  }
  s.B = Matrix(n, 2);
  s.C = Matrix(2, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < 2; ++j) s.B(i, j) = g(rng), s.C(j, i) = g(rng);
  s.D = Matrix::Zero(2, 2);
  if (!rotate) return s;
  Matrix M(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) M(i, j) = g(rng);
  Eigen::HouseholderQR<Matrix> qr(M);
  const Matrix Q = qr.householderQ() * Matrix::Identity(n, n);
  s.A = Q.transpose() * s.A * Q;
  s.B = Q.transpose() * s.B;
  s.C = s.C * Q;
  return s;
}

// The result of the fastest of `reps` calls (by its own seconds.total), so that the stage
// figures and the total come from the same call.
template <class Result, class F>
Result fastest(int reps, F&& f) {
  Result best = f();
  for (int i = 1; i < reps; ++i) {
    Result r = f();
    if (r.seconds.total < best.seconds.total) best = std::move(r);
  }
  return best;
}
}  // namespace

const char* method_name(GramianMethod m) {
  return m == GramianMethod::kModalClosedForm ? "closed" : "hammarl";
}

int main(int argc, char** argv) {
  modalab::bench::handle_help(
      argc, argv,
      "bench_reduction [--peer-dir DIR] [--modal-only] [N ...]: Hankel singular values\n"
      "and balanced truncation to order 20 of lightly damped modal systems of N states\n"
      "(default 100 400 1000; zeta = 0.005, w_k = k rad/s, 2 inputs, 2 outputs), in modal\n"
      "coordinates and rotated to a dense A. Per case: the seconds of each stage (Schur\n"
      "form, Gramian factors, Lo'Lc, its singular values), the total, and total / floor,\n"
      "where the floor is Schur + singular values (the LAPACK steps every square-root\n"
      "method takes). --peer-dir DIR writes each model (DIR/modal-N.bin, rotated-N.bin) and\n"
      "the timings (DIR/modalab.tsv) for bench/peers/side_by_side.sh. Never fails.\n");
  std::vector<int> sizes;
  std::string peer_dir;
  bool modal_only = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--peer-dir" && i + 1 < argc)
      peer_dir = argv[++i];
    else if (a == "--modal-only")
      modal_only = true;
    else
      sizes.push_back(modalab::bench::positive_integer("bench_reduction", "N", argv[i]));
  }
  if (sizes.empty()) sizes = {100, 400, 1000};
  for (bool rotate : {false, true}) {
    if (rotate && modal_only) break;
    const char* model = rotate ? "rotated" : "modal";
    std::printf("%s\n", rotate ? "A = Qᵀ·blockdiag·Q (orthogonal similarity: fully dense A)"
                               : "A = blockdiag([0 1; -w² -2ζw]) stored dense (modal coordinates)");
    std::printf("%6s %8s | %8s %9s %8s %8s %9s %7s | %9s %8s %10s %9s\n", "n", "gramians",
                "schur s", "gram. s", "prod. s", "svd s", "hsv s", "/floor", "bt20 s", "/floor",
                "bt20+err s", "err evals");
    for (int n : sizes) {
      const StateSpace s = dense_modal(n, 0.005, 1, rotate);
      if (!peer_dir.empty())
        modalab::bench::write_matrices(peer_dir + "/" + model + "-" + std::to_string(n) + ".bin",
                                       {&s.A, &s.B, &s.C, &s.D});
      const int reps = n <= 400 ? 3 : n <= 2000 ? 2 : 1;  // as bench/peers/peer_reduction.m
      const HsvResult h = fastest<HsvResult>(reps, [&] { return hankel_singular_values(s); });
      BalancedTruncationOptions o;
      o.order = 20;
      o.frequency_points = 0;
      const BalancedTruncationResult b =
          fastest<BalancedTruncationResult>(reps, [&] { return balanced_truncation(s, o); });
      o.frequency_points = 200;
      BalancedTruncationResult r = b;
      double t_bte = NAN;
      if (n <= 2000) {
        r = balanced_truncation(s, o);
        t_bte = r.seconds.total;
      }
      const ReductionSeconds &hs = h.seconds, &bs = b.seconds;
      const double t_hsv = hs.total, t_bt = bs.total;
      std::printf("%6d %8s | %8.3f %9.3f %8.3f %8.3f %9.3f %7.2f | %9.3f %8.2f %10.3f %9d\n", n,
                  method_name(h.gramian_method), hs.schur, hs.gramians, hs.product, hs.svd, t_hsv,
                  t_hsv / (hs.schur + hs.svd), t_bt, t_bt / (bs.schur + bs.svd), t_bte,
                  r.frequencies_evaluated);
      std::printf(
          "    sigma_1 %.6g  sigma_20 %.6g  sigma_21 %.6g  bound %.3g  hinf %.9g at %.7g rad/s\n",
          h.hsv(0), h.hsv(19), h.hsv(20), r.error_bound, r.hinf_error, r.hinf_frequency);
      std::fflush(stdout);
      if (!peer_dir.empty()) {
        const Matrix hsv = h.hsv;
        modalab::bench::write_matrices(
            peer_dir + "/" + model + "-" + std::to_string(n) + "-hsv.bin", {&hsv});
      }
      const std::string tag = std::string(model) + " " + std::to_string(n);
      modalab::bench::record_timing(peer_dir, "hsv " + tag, t_hsv);
      modalab::bench::record_timing(peer_dir, "bt20 " + tag, t_bt);
      if (std::isfinite(t_bte)) {
        // The reduce request's work (truncation and its H∞ error on the grid) beside
        // Octave's btamodred plus norm(G - G_r, inf), and the two error values.
        modalab::bench::record_timing(peer_dir, "bt20+err " + tag, t_bte);
        const Matrix err = Matrix::Constant(1, 1, r.hinf_error);
        modalab::bench::write_matrices(
            peer_dir + "/" + model + "-" + std::to_string(n) + "-hinf.bin", {&err});
      }
    }
  }
  return 0;
}
