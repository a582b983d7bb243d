# core: the numeric library, one static library per folder. Each links only the folders
# below it (docs/architecture.md, "The layers"; tests/layering_test.sh checks the includes),
# and core/module_link_check.cc links each one whole against just what it declares, so a
# call into a folder it does not declare fails the build. Eigen, LAPACK(E), FFTW3 (signal)
# and Ceres (identification); no DDS, no SQLite headers here. `modalab_core` is all of them.
find_library(LAPACKE_LIBRARY lapacke REQUIRED)
find_package(LAPACK REQUIRED)
# FFTW3 (double) for the real FFTs of core/signal; Debian ships no CMake config for it.
find_path(FFTW3_INCLUDE_DIR fftw3.h REQUIRED)
find_library(FFTW3_LIBRARY fftw3 REQUIRED)
# Ceres for parameter identification (core/synthesis joint stiffness, core/control
# traction-drive joint).
find_package(Ceres REQUIRED)

set(MODALAB_CORE_MODULES)
# modalab_core_module(NAME SOURCES file... CORE lower-folder... LIBS public... PRIVATE private...)
function(modalab_core_module name)
  cmake_parse_arguments(M "" "" "SOURCES;CORE;LIBS;PRIVATE" ${ARGN})
  set(target modalab_core_${name})
  add_library(${target} ${M_SOURCES})
  target_include_directories(${target} PUBLIC ${PROJECT_SOURCE_DIR})
  list(TRANSFORM M_CORE PREPEND modalab_core_)
  target_link_libraries(${target} PUBLIC modalab_core_detail ${M_CORE} ${M_LIBS} PRIVATE ${M_PRIVATE})
  # The link check: this folder's objects all linked, with only what it declares.
  add_executable(${target}_link_check module_link_check.cc)
  target_link_libraries(${target}_link_check PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,${target}>")
  set_target_properties(${target}_link_check PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/core/link_check)
  set(MODALAB_CORE_MODULES ${MODALAB_CORE_MODULES} ${target} PARENT_SCOPE)
endfunction()

# Header-only: error-message and number-formatting helpers (core/detail).
add_library(modalab_core_detail INTERFACE)
target_include_directories(modalab_core_detail INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(modalab_core_detail INTERFACE Eigen3::Eigen)

modalab_core_module(data SOURCES data/run.cc data/block_codec.cc data/dof.cc
  LIBS nlohmann_json::nlohmann_json PRIVATE ZLIB::ZLIB)  # zlib's CRC-32 for the block codec
modalab_core_module(linalg SOURCES linalg/blas_threads.cc linalg/schur.cc linalg/diagonal_blocks.cc
  LIBS Eigen3::Eigen PRIVATE ${LAPACKE_LIBRARY} ${LAPACK_LIBRARIES})
modalab_core_module(io SOURCES io/uff.cc io/json_matrix.cc io/text_file.cc io/time_history.cc
  io/csv_time_history.cc io/sample_source.cc
  CORE data LIBS Eigen3::Eigen nlohmann_json::nlohmann_json)
modalab_core_module(signal SOURCES signal/window.cc signal/spectra.cc signal/frf.cc signal/frf_set.cc
  CORE io data PRIVATE ${FFTW3_LIBRARY})
target_include_directories(modalab_core_signal PRIVATE ${FFTW3_INCLUDE_DIR})
modalab_core_module(modal SOURCES modal/modal_model.cc modal/plscf.cc modal/lsfd.cc
  modal/frf_synthesis.cc modal/uff_modes.cc modal/correlation.cc modal/ssi_cov.cc modal/era.cc
  modal/stabilization.cc modal/fit.cc modal/test_file.cc
  CORE signal io data PRIVATE ${LAPACKE_LIBRARY} ${LAPACK_LIBRARIES})
modalab_core_module(control SOURCES control/state_space.cc control/traction_drive.cc
  control/structure.cc control/care.cc control/dare.cc control/lqg.cc control/response.cc
  control/servo_spec.cc control/servo_analysis.cc control/traction_drive_identification.cc
  CORE linalg io PRIVATE Ceres::ceres ${LAPACKE_LIBRARY} ${LAPACK_LIBRARIES})
modalab_core_module(synthesis SOURCES synthesis/surface_fit.cc synthesis/spec_synthesis.cc
  synthesis/joint_element.cc synthesis/rigid_body.cc synthesis/residual_flexibility.cc
  synthesis/synthesis.cc synthesis/fbs.cc synthesis/spec.cc synthesis/joint_stiffness_identification.cc
  CORE modal io PRIVATE Ceres::ceres ${LAPACKE_LIBRARY} ${LAPACK_LIBRARIES})
modalab_core_module(reduction SOURCES reduction/lyapunov.cc reduction/balanced.cc
  reduction/modal.cc reduction/resonance_indices.cc reduction/channel_dynamics.cc
  reduction/reduce.cc reduction/reduce_request.cc
  CORE control modal signal linalg io data PRIVATE ${LAPACKE_LIBRARY} ${LAPACK_LIBRARIES})
modalab_core_module(sim SOURCES sim/rig.cc sim/paddle.cc
  CORE control synthesis modal io data)

add_library(modalab_core INTERFACE)
target_link_libraries(modalab_core INTERFACE ${MODALAB_CORE_MODULES})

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
target_link_libraries(modalab_camera PUBLIC modalab_core_io PRIVATE opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio)
add_executable(modalab_camera_link_check module_link_check.cc)
target_link_libraries(modalab_camera_link_check PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,modalab_camera>")
set_target_properties(modalab_camera_link_check PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/core/link_check)
# The tracking kernels need the loop vectoriser, which GCC runs fully only at -O3 (at -O2 it
# left the interpolation scalar: Lucas-Kanade 128 k point-frames/s against 212 k at -O3).
set_source_files_properties(video/tracking.cc PROPERTIES COMPILE_OPTIONS "-O3")
