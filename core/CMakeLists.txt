# core: the numeric library. Eigen + LAPACK only: no DDS, no SQLite headers here.
add_library(modalab_core
  data/run.cc
  data/block_codec.cc
  control/state_space.cc
  control/traction_drive.cc
  sim/rig.cc
  io/uff.cc
  io/time_history.cc
  io/csv_time_history.cc
)
target_include_directories(modalab_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(modalab_core PUBLIC Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json)
