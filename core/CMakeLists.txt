# core: the numeric library. Eigen + LAPACK only: no DDS, no SQLite headers here.
add_library(modalab_core
  data/run.cc
  data/block_codec.cc
  linalg/schur.cc
  reduction/lyapunov.cc
  reduction/balanced.cc
  reduction/modal.cc
  control/state_space.cc
  control/traction_drive.cc
  control/structure.cc
  control/care.cc
  control/response.cc
  control/servo_spec.cc
  control/servo_analysis.cc
  sim/rig.cc
  io/uff.cc
  io/json_matrix.cc
  io/time_history.cc
  io/csv_time_history.cc
  modal/modal_model.cc
)
target_include_directories(modalab_core PUBLIC ${PROJECT_SOURCE_DIR})
# LAPACK(E) for what Eigen lacks (ordered Schur, triangular Sylvester); OpenBLAS under it.
find_library(LAPACKE_LIBRARY lapacke REQUIRED)
find_package(LAPACK REQUIRED)
target_link_libraries(modalab_core PUBLIC Eigen3::Eigen
  PUBLIC nlohmann_json::nlohmann_json PRIVATE ${LAPACKE_LIBRARY} ${LAPACK_LIBRARIES})
