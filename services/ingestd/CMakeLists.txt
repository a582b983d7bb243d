add_library(modalab_ingest ingest_service.cc)
target_link_libraries(modalab_ingest PUBLIC modalab_services_common modalab_storage
  nlohmann_json::nlohmann_json)
add_executable(modalab-ingestd main.cc)
target_link_libraries(modalab-ingestd PRIVATE modalab_ingest)
