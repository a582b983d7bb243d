add_library(modalab_servo servo_service.cc)
target_link_libraries(modalab_servo PUBLIC modalab_run_reader)
add_executable(modalab-servod main.cc)
target_link_libraries(modalab-servod PRIVATE modalab_servo nlohmann_json::nlohmann_json)
