// A dense matrix from JSON rows ([[...], [...]]), as the rig file, the servo spec and the
// state-space model JSON of CONTRACT.md write it.
#pragma once

#include <Eigen/Dense>
#include <nlohmann/json.hpp>
#include <string>

namespace modalab::core::io {

// Throws std::invalid_argument "<where>: ..." naming the key, the row or the entry at
// fault: a missing key, rows of unequal length, a non-number.
Eigen::MatrixXd matrix_from_json(const nlohmann::json& object, const std::string& where,
                                 const char* key);

}  // namespace modalab::core::io
