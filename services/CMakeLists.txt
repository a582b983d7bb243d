# services/common: participant, QoS, request/reply, status, signals, the security keystore.
# One folder per daemon.
find_package(OpenSSL REQUIRED)
add_library(modalab_services_common
  common/dds.cc common/convert.cc common/process.cc common/rpc.cc common/status.cc
  common/cli.cc common/run_json.cc common/child_process.cc
  common/plot.cc common/keystore.cc)
target_include_directories(modalab_services_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(modalab_services_common PUBLIC modalab_core modalab_idl
  CLI11::CLI11 spdlog::spdlog nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE ${OpenCV_LIBS} OpenSSL::Crypto)
target_compile_definitions(modalab_services_common PRIVATE
  MODALAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}" MODALAB_VERSION="${MODALAB_VERSION}")

# Reading stored runs (from the ingest service over DDS, or a store file) and finding stored
# results lab-wide, for the analysis services and the lab client.
add_library(modalab_run_reader common/run_reader.cc common/result_finder.cc)
target_link_libraries(modalab_run_reader PUBLIC modalab_services_common modalab_storage)

add_subdirectory(ingestd)
add_subdirectory(servod)
add_subdirectory(reduced)
add_subdirectory(modald)
add_subdirectory(synthd)
