// A measurement degree of freedom: a node and a direction, UFF's convention (1..3 X, Y, Z,
// 4..6 RX, RY, RZ; a negative direction the opposite sense; 0 a scalar). Here, below every
// layer that names DOFs (signal's FRF sets, modal models, synthesis, reduction), so that
// core/signal need not include core/modal for it.
#pragma once

#include <cstdint>

namespace modalab::core::data {

struct Dof {
  int32_t node = 0;
  int32_t direction = 0;
  bool operator==(const Dof&) const = default;
};

}  // namespace modalab::core::data
