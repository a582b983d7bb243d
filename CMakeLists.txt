cmake_minimum_required(VERSION 3.25)
project(modalab VERSION 0.15.0 LANGUAGES C CXX)

# modalab: a DDS data service for structural-dynamics test labs. See ../shared/DESIGN.md
# (architecture) and docs/ (formats). Dependency direction: core -> Eigen/LAPACK;
# storage -> core; idl -> Fast DDS; services -> core, storage, idl; clients -> idl, client code.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(MODALAB_BUILD_TESTS "Build the test suite" ON)
option(MODALAB_BUILD_BENCH "Build the benchmarks" ON)
# OFF builds only core/ and storage/ with their unit tests (no DDS): quick for library work.
option(MODALAB_WITH_SERVICES "Build the IDL, services and clients" ON)
# libFuzzer harnesses (clang; tests/fuzz, bench/fuzz.sh) instead of their corpus replays.
option(MODALAB_FUZZ "Build the libFuzzer harnesses (needs clang)" OFF)

find_package(fastcdr REQUIRED)
find_package(fastrtps 2.9 REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(SQLite3 REQUIRED)
find_package(ZLIB REQUIRED)  # its CRC-32 (core/data/block_codec.cc)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)
find_program(FASTDDSGEN fastddsgen REQUIRED)

# Every binary in build/bin, so `modalab up`/`demo` find their siblings the same way
# in the build tree and when installed.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# Every binary reports this version (modalab status, --version).
set(MODALAB_VERSION ${PROJECT_VERSION})

add_subdirectory(core)
add_subdirectory(storage)
if(MODALAB_WITH_SERVICES)
  add_subdirectory(idl)
  add_subdirectory(services)
  add_subdirectory(clients)
endif()

# Installed layout: binaries in bin/, QoS profiles in share/modalab/qos (where
# services::find_qos_file looks beside the executable).
include(GNUInstallDirs)
if(MODALAB_WITH_SERVICES)
  install(TARGETS modalab modalab-acquire modalab-ingestd modalab-modald modalab-synthd modalab-reduced modalab-servod RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(FILES deploy/qos/modalab.xml deploy/qos/modalab-discovery-client.xml
          DESTINATION ${CMAKE_INSTALL_DATADIR}/modalab/qos)
endif()

if(MODALAB_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(MODALAB_BUILD_BENCH)
  add_subdirectory(bench)
endif()
