# benchmarks: print figures, never part of the test run (docs/benchmarks.md)

# Hankel singular values and balanced truncation to order 20, n = 100/400/1000, per stage and
# against the LAPACK floor; bench/peers/side_by_side.sh runs Octave beside it (docs/reduction.md).
add_executable(bench_reduction reduction_bench.cc)
target_link_libraries(bench_reduction PRIVATE modalab_core)

# Component mode synthesis: 3 components × 30 modes × 200 nodes up to 40 components (docs/synthesis.md).
add_executable(bench_synthesis synthesis_bench.cc)
target_link_libraries(bench_synthesis PRIVATE modalab_core)

# pLSCF end to end, 50 FRFs x 10 000 lines, orders up to 240, vs sdypy-EMA (docs/benchmarks.md).
add_executable(bench_plscf plscf_bench.cc)
target_link_libraries(bench_plscf PRIVATE modalab_core)

# SSI-COV end to end, 16 channels × 360 000 samples, one thread (docs/benchmarks.md).
add_executable(bench_ssi ssi_bench.cc)
target_link_libraries(bench_ssi PRIVATE modalab_core)

# FRF estimation (H1/Hv) at lab scale: 2 and 4 references x 48 outputs, 51.2 kHz x 60 s.
add_executable(bench_signal signal_bench.cc)
target_link_libraries(bench_signal PRIVATE modalab_core)

# CARE/LQR, dense n = 100/400/1000 and modal structures, per stage; Octave's care beside it
# through bench/peers/side_by_side.sh (docs/servo.md).
add_executable(bench_control control_bench.cc)
target_link_libraries(bench_control PRIVATE modalab_core)

# Grey-box identification of the traction-drive joint from a 10 s joint run (docs/servo.md).
add_executable(bench_identification identification_bench.cc)
target_link_libraries(bench_identification PRIVATE modalab_core)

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

# Time for N participants (one per process) to discover, and secured to authenticate, each other.
add_executable(bench_discovery discovery.cc)
target_link_libraries(bench_discovery PRIVATE modalab_services_common nlohmann_json::nlohmann_json)

# The soak's referee (bench/soak.sh): a stored run against its generator, bit for bit.
add_executable(bench_soak_check soak_check.cc)
target_link_libraries(bench_soak_check PRIVATE modalab_core modalab_storage SQLite::SQLite3 nlohmann_json::nlohmann_json)

# Point tracking (LK, SOF, NCC): point-frames/s on 21 x 21 subsets, one thread, and accuracy on
# a rendered 2000 fps recording; bench/peers/tracking_side_by_side.sh runs pyIDI beside it
# (docs/camera.md).
add_executable(bench_tracking tracking_bench.cc)
target_link_libraries(bench_tracking PRIVATE modalab_camera)
