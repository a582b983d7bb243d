# core: the numeric library. Eigen, LAPACK(E), FFTW3 (signal) and Ceres (identification);
# no DDS, no SQLite headers here.
add_library(modalab_core
  data/run.cc
  data/block_codec.cc
  linalg/blas_threads.cc
  linalg/schur.cc
  reduction/lyapunov.cc
  reduction/balanced.cc
  reduction/modal.cc
  reduction/resonance_indices.cc
  reduction/channel_dynamics.cc
  reduction/reduce.cc
  control/state_space.cc
  control/traction_drive.cc
  control/structure.cc
  control/care.cc
  control/dare.cc
  control/lqg.cc
  control/response.cc
  control/servo_spec.cc
  control/servo_analysis.cc
  control/joint_identification.cc
  sim/rig.cc
  io/uff.cc
  io/json_matrix.cc
  io/text_file.cc
  io/time_history.cc
  io/csv_time_history.cc
  io/sample_source.cc
  modal/modal_model.cc
  modal/plscf.cc
  modal/lsfd.cc
  modal/frf_synthesis.cc
  modal/uff_modes.cc
  synthesis/surface_fit.cc
  synthesis/spec_synthesis.cc
  synthesis/joint_element.cc
  synthesis/rigid_body.cc
  synthesis/residual_flexibility.cc
  synthesis/synthesis.cc
  synthesis/fbs.cc
  synthesis/spec.cc
  synthesis/joint_identification.cc
  sim/paddle.cc
  modal/correlation.cc
  modal/ssi_cov.cc
  modal/era.cc
  modal/stabilization.cc
  signal/window.cc
  signal/spectra.cc
  signal/frf.cc
  modal/fit.cc
)
target_include_directories(modalab_core PUBLIC ${PROJECT_SOURCE_DIR})
# LAPACK(E) for what Eigen lacks (ordered Schur, triangular Sylvester); OpenBLAS under it.
find_library(LAPACKE_LIBRARY lapacke REQUIRED)
find_package(LAPACK REQUIRED)
target_link_libraries(modalab_core PUBLIC Eigen3::Eigen
  PUBLIC nlohmann_json::nlohmann_json PRIVATE ${LAPACKE_LIBRARY} ${LAPACK_LIBRARIES})
# FFTW3 (double) for the real FFTs of core/signal; Debian ships no CMake config for it.
find_path(FFTW3_INCLUDE_DIR fftw3.h REQUIRED)
find_library(FFTW3_LIBRARY fftw3 REQUIRED)
target_include_directories(modalab_core PRIVATE ${FFTW3_INCLUDE_DIR})
target_link_libraries(modalab_core PRIVATE ${FFTW3_LIBRARY})
# zlib's CRC-32 for the block codec (core/data/block_codec.cc).
target_link_libraries(modalab_core PRIVATE ZLIB::ZLIB)
# Ceres for parameter identification (core/synthesis joint stiffness, core/control
# traction-drive joint).
find_package(Ceres REQUIRED)
target_link_libraries(modalab_core PRIVATE Ceres::ceres)

# Camera measurement: recordings read frame by frame (core/io/recording*) and point tracking
# (core/video). Its own target so OpenCV stays out of everything else in core; OpenCV's
# headers stay in its .cc files.
add_library(modalab_camera
  io/recording.cc
  io/recording_opencv.cc
  video/tracking.cc
  video/magnify.cc
  sim/camera.cc
)
target_include_directories(modalab_camera PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(modalab_camera SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(modalab_camera PUBLIC modalab_core PRIVATE opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio)
# The tracking kernels need the loop vectoriser, which GCC runs fully only at -O3 (at -O2 it
# left the interpolation scalar: Lucas-Kanade 128 k point-frames/s against 212 k at -O3).
set_source_files_properties(video/tracking.cc PROPERTIES COMPILE_OPTIONS "-O3")
