// Numbers and points as core/synthesis' messages and warnings print them (internal to
// core/synthesis; not part of the public API).
#pragma once

#include <Eigen/Core>
#include <string>

#include "core/detail/format.h"

namespace modalab::core::synthesis::internal {

// `v` to `precision` significant digits: 0.1235, 1.235e+04.
inline std::string fmt(double v, int precision = 4) { return detail::number(v, precision); }

// A point "(x, y, z)", each coordinate as fmt(v).
inline std::string fmt(const Eigen::Vector3d& p) {
  return "(" + fmt(p.x()) + ", " + fmt(p.y()) + ", " + fmt(p.z()) + ")";
}

}  // namespace modalab::core::synthesis::internal
