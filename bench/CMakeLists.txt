# benchmarks: print figures, never part of the test run (docs/benchmarks.md)

# Raw DDS throughput of SampleBlocks between two processes, no store.
add_executable(bench_dds_throughput dds_throughput.cc)
target_link_libraries(bench_dds_throughput PRIVATE modalab_services_common
  nlohmann_json::nlohmann_json)
