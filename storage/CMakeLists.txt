# storage: the Store interface and its SQLite implementation. Depends on core only.
add_library(modalab_storage
  sqlite_store.cc
  sqlite_salvage.cc
)
target_include_directories(modalab_storage PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(modalab_storage PUBLIC modalab_core PRIVATE SQLite::SQLite3 nlohmann_json::nlohmann_json)

# Test support: a fault-injecting SQLite VFS (disk full, fsync and write errors).
add_library(modalab_storage_testing
  fault_vfs.cc
)
target_include_directories(modalab_storage_testing PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(modalab_storage_testing PUBLIC SQLite::SQLite3)
