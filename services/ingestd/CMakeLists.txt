add_library(modalab_ingest ingest_service.cc)
target_link_libraries(modalab_ingest PUBLIC modalab_services_common modalab_storage
  nlohmann_json::nlohmann_json)
add_executable(modalab-ingestd main.cc)
target_link_libraries(modalab-ingestd PRIVATE modalab_ingest)

# In-process tests of the take -> check -> commit pipeline (CTest: IngestPipeline.*).
# The root calls enable_testing() after add_subdirectory(services), so this directory
# writes no CTest file of its own: the discovered tests are included from the root's.
if(MODALAB_BUILD_TESTS)
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_executable(ingest_service_test ingest_service_test.cc)
  target_link_libraries(ingest_service_test PRIVATE modalab_ingest modalab_storage_testing
    SQLite::SQLite3 GTest::gtest GTest::gtest_main)
  gtest_discover_tests(ingest_service_test DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT 300 LABELS unit)
  get_property(_ingest_test_files DIRECTORY PROPERTY TEST_INCLUDE_FILES)
  set_property(DIRECTORY ${PROJECT_SOURCE_DIR} APPEND PROPERTY TEST_INCLUDE_FILES
    ${_ingest_test_files})
endif()
