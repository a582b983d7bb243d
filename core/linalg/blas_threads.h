// How many threads OpenBLAS uses, set for a scope. Two cores' worth of OpenBLAS threads
// speed up GEMM-rich work (CARE doubling: 0.22 s instead of 0.31 s at n = 400), but slow
// down LAPACK's Schur form and bidiagonalisation below n ≈ 1000 (dgees at n = 400: 0.073 s
// instead of 0.059 s) and steal the second core from our own parallel sections, where
// OpenBLAS's idle threads spin (docs/reduction.md). The setting is process-wide and
// OpenBLAS does not promise that changing it is safe while another thread is inside a BLAS
// call, so a scope opens only where no other thread of ours calls BLAS (the daemons serve
// one request at a time; solve_care joins its checks' thread first). Without OpenBLAS
// (another BLAS behind the same interface) this does nothing.
#pragma once

namespace modalab::core::linalg {

class BlasThreads {
 public:
  explicit BlasThreads(int threads);
  ~BlasThreads();
  BlasThreads(const BlasThreads&) = delete;
  BlasThreads& operator=(const BlasThreads&) = delete;

 private:
  int previous_ = 0;  // 0: nothing to restore
};

// Below this order the Schur form and the SVD run single-threaded (measured crossover).
constexpr long kSingleThreadedLapackBelow = 1000;

}  // namespace modalab::core::linalg
