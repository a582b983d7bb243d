#include "core/linalg/diagonal_blocks.h"

#include <cmath>

namespace modalab::core::linalg {

DiagonalBlocks diagonal_blocks(const Eigen::MatrixXd& A, double threshold) {
  const Eigen::Index n = A.rows();
  DiagonalBlocks out;
  std::vector<size_t> owner(size_t(n), 0);
  for (Eigen::Index i = 0; i < n;) {
    const Eigen::Index size =
        i + 1 < n && (std::abs(A(i, i + 1)) > threshold || std::abs(A(i + 1, i)) > threshold) ? 2
                                                                                              : 1;
    for (Eigen::Index k = i; k < i + size; ++k) owner[size_t(k)] = out.blocks.size();
    out.blocks.push_back({i, size});
    i += size;
  }
  for (Eigen::Index c = 0; c < n; ++c)
    for (Eigen::Index r = 0; r < n; ++r)
      if (owner[size_t(r)] != owner[size_t(c)] && std::abs(A(r, c)) > threshold) {
        out.coupling = {r, c};
        return out;
      }
  return out;
}

}  // namespace modalab::core::linalg
