#include "core/linalg/blas_threads.h"

// OpenBLAS's own controls, declared weak: absent when another BLAS is linked.
extern "C" {
void openblas_set_num_threads(int) __attribute__((weak));
int openblas_get_num_threads(void) __attribute__((weak));
}

namespace modalab::core::linalg {

BlasThreads::BlasThreads(int threads) {
  if (!openblas_set_num_threads || !openblas_get_num_threads) return;
  previous_ = openblas_get_num_threads();
  if (previous_ == threads) {
    previous_ = 0;
    return;
  }
  openblas_set_num_threads(threads);
}

BlasThreads::~BlasThreads() {
  if (previous_ > 0) openblas_set_num_threads(previous_);
}

}  // namespace modalab::core::linalg
