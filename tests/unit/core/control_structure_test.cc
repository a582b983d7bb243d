// Controllability / observability by the staircase form and PBH (core/control/structure.h),
// against journal note 2's findings on the traction-drive joint.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "core/control/structure.h"
#include "core/control/traction_drive.h"

using namespace modalab::core::control;

namespace {

// Block-diagonal test pair with a known uncontrollable part: mode -3 and pair 1 ± 2j are
// not reached by B; then a random orthogonal change of coordinates hides the structure.
struct Hidden {
  Eigen::MatrixXd A, B;
};
Hidden hidden_uncontrollable(unsigned seed) {
  std::mt19937 g(seed);
  std::normal_distribution<double> nd;
  const int nc = 4, nu = 3, n = nc + nu, m = 2;
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n), B = Eigen::MatrixXd::Zero(n, m);
  for (int i = 0; i < nc; ++i)
    for (int j = 0; j < nc; ++j) A(i, j) = nd(g);
  for (int i = 0; i < nc; ++i)
    for (int j = nc; j < n; ++j) A(i, j) = nd(g);  // coupling from the uncontrollable part
  A(4, 4) = -3;
  A(5, 5) = 1;
  A(5, 6) = 2;
  A(6, 5) = -2;
  A(6, 6) = 1;
  for (int i = 0; i < nc; ++i)
    for (int j = 0; j < m; ++j) B(i, j) = nd(g);
  Eigen::MatrixXd M(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) M(i, j) = nd(g);
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(M);
  Eigen::MatrixXd V = qr.householderQ();
  return {V * A * V.transpose(), V * B};
}

}  // namespace

TEST(Staircase, FindsAHiddenUncontrollableBlock) {
  for (unsigned seed : {1u, 2u, 3u}) {
    Hidden h = hidden_uncontrollable(seed);
    StructureResult r = controllability(h.A, h.B);
    EXPECT_EQ(r.dimension, 4);
    EXPECT_FALSE(r.complete());
    ASSERT_EQ(r.uncontrollable_eigenvalues.size(), 3);
    std::vector<std::complex<double>> expect = {{-3, 0}, {1, 2}, {1, -2}};
    for (auto e : expect) {
      double best = 1e9;
      for (Eigen::Index i = 0; i < 3; ++i)
        best = std::min(best, std::abs(r.uncontrollable_eigenvalues(i) - e));
      EXPECT_LT(best, 1e-10) << e;
    }
    EXPECT_TRUE(r.pbh_consistent);
    int flagged = 0;
    for (const PbhMargin& pm : r.pbh) flagged += !pm.controllable;
    EXPECT_EQ(flagged, 2);  // -3 and the pair 1 ± 2j (listed once)
    // Invariants: Z orthogonal, the staircase form is Zᵀ A Z, no input reaches the rest.
    EXPECT_LT((r.Z.transpose() * r.Z - Eigen::MatrixXd::Identity(7, 7)).norm(), 1e-13);
    EXPECT_LT((r.Z * r.A_staircase * r.Z.transpose() - h.A).norm(), 1e-12 * h.A.norm());
    EXPECT_LT((r.Z.transpose() * h.A * r.Z).bottomLeftCorner(3, 4).norm(), 1e-12 * h.A.norm());
    EXPECT_LT((r.Z.transpose() * h.B).bottomRows(3).norm(), 1e-12 * h.B.norm());
    EXPECT_GT(r.smallest_kept, 1e3 * r.largest_dropped);
  }
}

TEST(Staircase, ControllableChainAndObservabilityByDuality) {
  // x1' = x2, ..., x5' = u: a chain of integrators, controllable in 5 steps of rank 1.
  const int n = 5;
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n), B = Eigen::MatrixXd::Zero(n, 1);
  for (int i = 0; i + 1 < n; ++i) A(i, i + 1) = 1;
  B(n - 1, 0) = 1;
  StructureResult r = controllability(A, B);
  EXPECT_TRUE(r.complete());
  EXPECT_EQ(r.block_sizes, (std::vector<Eigen::Index>{1, 1, 1, 1, 1}));
  // Measuring x1 observes everything; measuring x5 only x5 (the others don't feed it).
  Eigen::MatrixXd C1 = Eigen::MatrixXd::Zero(1, n), C5 = C1;
  C1(0, 0) = 1;
  C5(0, n - 1) = 1;
  EXPECT_EQ(observability(A, C1).dimension, n);
  EXPECT_EQ(observability(A, C5).dimension, 1);
}

TEST(Staircase, RejectsBadInput) {
  EXPECT_THROW(controllability(Eigen::MatrixXd::Zero(2, 3), Eigen::MatrixXd::Zero(2, 1)),
               std::invalid_argument);
  EXPECT_THROW(controllability(Eigen::MatrixXd::Zero(2, 2), Eigen::MatrixXd::Zero(3, 1)),
               std::invalid_argument);
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(2, 2);
  A(0, 1) = NAN;
  EXPECT_THROW(controllability(A, Eigen::MatrixXd::Ones(2, 1)), std::invalid_argument);
  StructureOptions o;
  o.rank_tolerance = -1;
  try {
    controllability(Eigen::MatrixXd::Zero(2, 2), Eigen::MatrixXd::Ones(2, 1), o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("rank_tolerance"), std::string::npos);
  }
}

// --- Journal note 2, "Performance Evaluation" --------------------------------------------

TEST(TractionDriveStructure, ControllableWithBothTorques) {
  // "it was verified that the controllability condition is satisfied"
  StructureResult r = controllability(traction_drive_model({}));
  EXPECT_EQ(r.dimension, 8);
  EXPECT_TRUE(r.pbh_consistent);
  for (const PbhMargin& pm : r.pbh) EXPECT_TRUE(pm.controllable) << pm.eigenvalue;
  // The rank decisions are clear-cut: the smallest singular value kept is far above the
  // tolerance.
  EXPECT_GT(r.smallest_kept, 1e3 * StructureOptions{}.rank_tolerance);
}

TEST(TractionDriveStructure, ObservabilityTableOfTheNote) {
  const StateSpace s = traction_drive_model({});
  // "observable" with all four outputs
  StructureResult all = observability(s);
  EXPECT_EQ(all.dimension, 8);
  EXPECT_TRUE(all.pbh_consistent);

  auto subsets = observability_by_output_subsets(s);
  ASSERT_EQ(subsets.size(), 15u);
  auto dim = [&](std::vector<int> outs) {
    for (const auto& o : subsets)
      if (o.outputs == outs) return o.dimension;
    ADD_FAILURE() << "subset not listed";
    return Eigen::Index(-1);
  };
  EXPECT_EQ(dim({0, 1, 2, 3}), 8);
  // "observable with the two motion variables (roll and pitch angles) alone"
  EXPECT_EQ(dim({2, 3}), 8);
  // "only four of the eight state variables can be estimated" from one of them
  EXPECT_EQ(dim({2}), 4);
  EXPECT_EQ(dim({3}), 4);
  for (const auto& o : subsets) {
    std::string name;
    for (int i : o.outputs) name += s.outputs[size_t(i)] + " ";
    std::cout << "  outputs { " << name << "}: observable dimension " << o.dimension << "\n";
  }

  // PBH agrees with the staircase for roll alone: the four unobservable modes are the
  // pitch subsystem's (a flexible pair, one real pole and one free integrator).
  Eigen::MatrixXd C = s.C.row(2);
  StructureResult roll = observability(s.A, C);
  EXPECT_EQ(roll.dimension, 4);
  EXPECT_TRUE(roll.pbh_consistent);
  int unobservable = 0;
  for (const PbhMargin& pm : roll.pbh)
    unobservable += pm.deficiency * (pm.eigenvalue.imag() > 0 ? 2 : 1);
  EXPECT_EQ(unobservable, 4);
  std::cout << "  roll alone: smallest kept " << roll.smallest_kept << ", largest dropped "
            << roll.largest_dropped << "\n";
  for (const PbhMargin& pm : roll.pbh)
    std::cout << "    PBH " << pm.eigenvalue << " x" << pm.multiplicity << " deficiency "
              << pm.deficiency << " margin " << pm.margin << "\n";
}
