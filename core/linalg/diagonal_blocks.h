// The one scan for "is A block diagonal with 1×1 and 2×2 blocks" (a structure in real
// modal coordinates), shared by the CARE's modal Newton method (core/control/care.cc),
// modal truncation's blocks (core/reduction/modal.cc) and modal_form's already-modal test.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <utility>
#include <vector>

namespace modalab::core::linalg {

struct DiagonalBlock {
  Eigen::Index first = 0;  // its first row (and column)
  Eigen::Index size = 1;   // 1 or 2
};

struct DiagonalBlocks {
  std::vector<DiagonalBlock> blocks;  // in order, covering 0..n-1
  // When an entry outside the blocks exceeds the threshold: the first such (row, column),
  // scanning column by column; the blocks are then not a block-diagonal structure.
  std::optional<std::pair<Eigen::Index, Eigen::Index>> coupling;
};

// The 1×1/2×2 diagonal blocks of the square matrix A: a 2×2 block starts at row i when
// |A(i, i+1)| or |A(i+1, i)| exceeds `threshold` (≥ 0; 0: any nonzero entry), then every
// entry outside the blocks is compared with it. O(n²) reads, stopping at the first
// coupling. Preconditions: A square and finite (not checked: a NaN compares as no entry;
// callers validate their models first).
DiagonalBlocks diagonal_blocks(const Eigen::MatrixXd& A, double threshold = 0.0);

}  // namespace modalab::core::linalg
