// One column of a SQLite row as text: the store and its salvage read rows the same way.
// Internal to storage/ (SQLite is a private dependency of the library).
#pragma once

#include <sqlite3.h>

#include <string>

namespace modalab::storage {

// Column i of the current row as UTF-8 bytes (empty for NULL), embedded NULs kept.
inline std::string column_text(sqlite3_stmt* s, int i) {
  const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s, i));
  return p ? std::string(p, size_t(sqlite3_column_bytes(s, i))) : std::string();
}

}  // namespace modalab::storage
