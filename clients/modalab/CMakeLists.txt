add_executable(modalab main.cc commands.cc commands_runs.cc commands_watch.cc commands_lab.cc
  commands_servo.cc commands_reduce.cc commands_fit.cc
  commands_synth.cc commands_security.cc commands_store.cc camera_plot.cc)
target_link_libraries(modalab PRIVATE modalab_run_reader modalab_core
  modalab_storage)
# Camera runs: shapes over the reference frame (camera_plot.cc), the demo's filmed cantilever.
target_link_libraries(modalab PRIVATE modalab_camera ${OpenCV_LIBS})
target_include_directories(modalab SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
