# storage unit tests (owned by the storage work)
modalab_unit_test(storage_test
  SOURCES sqlite_store_test.cc fault_vfs_test.cc concurrency_test.cc sqlite_salvage_test.cc
  LIBS modalab_storage modalab_storage_testing SQLite::SQLite3 GTest::gmock Threads::Threads nlohmann_json::nlohmann_json)

# Prints write/read throughput for docs/storage.md; not run by CTest (no test on time).
add_executable(storage_throughput storage_throughput.cc)
target_link_libraries(storage_throughput PRIVATE modalab_storage GTest::gtest)
