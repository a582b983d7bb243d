# benchmarks: print figures, never part of the test run (docs/benchmarks.md)

# Hankel singular values and balanced truncation to order 20, n = 100/400/1000 (docs/reduction.md).
add_executable(bench_reduction reduction_bench.cc)
target_link_libraries(bench_reduction PRIVATE modalab_core)

# Core-only benchmarks above this line; the ones below need the services' libraries.
if(NOT MODALAB_WITH_SERVICES)
  return()
endif()

# Raw DDS throughput of SampleBlocks between two processes, no store.
add_executable(bench_dds_throughput dds_throughput.cc)
target_link_libraries(bench_dds_throughput PRIVATE modalab_services_common
  nlohmann_json::nlohmann_json)

# CPU cost of each stage of a block's path (generate, copies, CDR, checks, CRC, SQLite).
add_executable(bench_stage_costs stage_costs.cc)
target_link_libraries(bench_stage_costs PRIVATE modalab_services_common modalab_storage
  nlohmann_json::nlohmann_json)
