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

// The rows of M as JSON ([[...], [...]]), the inverse of matrix_from_json.
nlohmann::ordered_json matrix_to_json(const Eigen::MatrixXd& M);

}  // namespace modalab::core::io
