add_library(modalab_client_common ../common/run_reader.cc)
target_link_libraries(modalab_client_common PUBLIC modalab_services_common modalab_storage)
add_executable(modalab main.cc commands.cc commands_runs.cc commands_watch.cc commands_lab.cc
  commands_servo.cc commands_reduce.cc)
target_link_libraries(modalab PRIVATE modalab_client_common modalab_servo modalab_reduction_service)
