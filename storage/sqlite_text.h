// One column of a SQLite row as text: the store and its salvage read rows the same way.
// Internal to storage/ (SQLite is a private dependency of the library).
#pragma once

#include <sqlite3.h>

#include <string>

namespace modalab::storage {

// 1 when the results table has the request_id column (schema 4), else 0: the store's
// migration and the salvage of an older store ask it.
inline constexpr const char* kResultsHaveRequestIdSql =
    "SELECT count(*) FROM pragma_table_info('results') WHERE name = 'request_id'";

// Column i of the current row as UTF-8 bytes (empty for NULL), embedded NULs kept.
inline std::string column_text(sqlite3_stmt* s, int i) {
  const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s, i));
  return p ? std::string(p, size_t(sqlite3_column_bytes(s, i))) : std::string();
}

}  // namespace modalab::storage
