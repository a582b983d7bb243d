# Multi-process tests on loopback: the real binaries as separate processes, each test on
# its own domain id, partition and temporary store.
add_executable(integration_test data_path_test.cc ingest_protocol_test.cc cli_test.cc
  servo_test.cc reduce_test.cc fit_test.cc synth_test.cc bad_input_test.cc security_test.cc camera_test.cc
  scale_out_test.cc shards_test.cc participant_restart_test.cc)
target_link_libraries(integration_test PRIVATE modalab_services_common modalab_storage modalab_camera SQLite::SQLite3
  GTest::gtest GTest::gtest_main nlohmann_json::nlohmann_json)
target_compile_definitions(integration_test PRIVATE MODALAB_BIN_DIR="${CMAKE_BINARY_DIR}/bin"
  MODALAB_SHARED_DATA="${MODALAB_SHARED_DATA}" MODALAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  MODALAB_VERSION="${MODALAB_VERSION}")
add_dependencies(integration_test modalab modalab-acquire modalab-ingestd modalab-servod
  modalab-reduced modalab-modald modalab-synthd dds_peer)

# One end of a reliable sample stream, for participant_restart_test.cc.
add_executable(dds_peer dds_peer.cc)
target_link_libraries(dds_peer PRIVATE modalab_services_common)
# Run alone (RUN_SERIAL): the large-run fit, which keeps both cores busy for a minute.
# (The tests that kill a process and start another ran alone too, until session 15 found
# why a restarted process was sometimes never reached beside other tests: Fast DDS 2.9.1
# reused the killed one's shared-memory ports, participant_restart_test.cc.)
set(serial_tests "FitService.ARunFarLargerThanTheServicesMemoryIsFittedPieceByPiece")
gtest_discover_tests(integration_test DISCOVERY_TIMEOUT 60 TEST_FILTER "-${serial_tests}"
  PROPERTIES TIMEOUT 300 LABELS integration FIXTURES_REQUIRED dds_shm)
gtest_discover_tests(integration_test DISCOVERY_TIMEOUT 60 TEST_FILTER "${serial_tests}"
  PROPERTIES TIMEOUT 300 LABELS integration FIXTURES_REQUIRED dds_shm RUN_SERIAL TRUE)

# A process killed with SIGKILL (the crash and restart tests do it) leaves its Fast DDS
# shared-memory segment in /dev/shm: up to 32 MiB of RAM each, never reclaimed (2.7 GB had
# piled up on the lab machine). `fastdds shm clean` removes the segments whose owner is
# gone (it takes their lock; live ones are locked), once after the tests that leave them.
find_program(MODALAB_FASTDDS fastdds REQUIRED)
add_test(NAME dds_shm_cleanup COMMAND ${MODALAB_FASTDDS} shm clean)
set_tests_properties(dds_shm_cleanup PROPERTIES FIXTURES_CLEANUP dds_shm LABELS integration
  TIMEOUT 60)

# A Cyclone DDS reader of our run and channel topics (the test cyclone_interop).
add_subdirectory(cyclone_reader)
include(${CMAKE_CURRENT_SOURCE_DIR}/deploy_tests.cmake)

# The install rules install every daemon, both clients and the QoS profiles.
add_test(NAME install_layout COMMAND ${MODALAB_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh
  ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(install_layout PROPERTIES LABELS integration TIMEOUT 120)
