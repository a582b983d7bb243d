add_library(modalab_acquire_lib acquire/streamer.cc acquire/sources.cc acquire/video_source.cc)
target_link_libraries(modalab_acquire_lib PUBLIC modalab_services_common PRIVATE modalab_camera)
add_executable(modalab-acquire acquire/main.cc)
target_link_libraries(modalab-acquire PRIVATE modalab_acquire_lib nlohmann_json::nlohmann_json)

add_subdirectory(modalab)
