# Fuzz harnesses (issue 15, docs/hardening.md): every untrusted reader gets one
# (LLVMFuzzerTestOneInput in fuzz_NAME.cc). Two builds of the same harnesses:
#  - MODALAB_FUZZ=ON (preset "fuzz", clang): fuzz_NAME, libFuzzer with ASan + UBSan;
#    bench/fuzz.sh runs them and files every finding under tests/data/fuzz/NAME.
#  - every other build: fuzz_NAME_replay, the harness run once over each file of its
#    corpus (the findings, the seeds and the real files), under ASan + UBSan too (gcc), as
#    a ctest on every run. The sources under test are compiled into each target with the
#    sanitizers, rather than linked from modalab_core, so that they are instrumented.
set(fuzz_sources
  ${PROJECT_SOURCE_DIR}/core/io/uff.cc
  ${PROJECT_SOURCE_DIR}/core/io/time_history.cc
  ${PROJECT_SOURCE_DIR}/core/io/csv_time_history.cc
  ${PROJECT_SOURCE_DIR}/core/io/text_file.cc
  ${PROJECT_SOURCE_DIR}/core/data/run.cc
  ${PROJECT_SOURCE_DIR}/core/data/block_codec.cc)
set(fuzz_data ${PROJECT_SOURCE_DIR}/tests/data)
set(corpus_uff ${fuzz_data}/fuzz/uff ${fuzz_data}/uff_two_channel_58.uff ${fuzz_data}/uff_modes_55.uff
  ${MODALAB_SHARED_DATA}/uff)
set(corpus_csv ${fuzz_data}/fuzz/csv)
set(corpus_block_codec ${fuzz_data}/fuzz/block_codec)
set(corpus_recording ${fuzz_data}/fuzz/recording ${MODALAB_SHARED_DATA}/video/data_small_cine.cine)
set(sanitize -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)

# The camera readers' harness builds recording.cc alone (fuzz_recording.cc stands in for
# the OpenCV-backed readers it names).
set(fuzz_sources_recording ${PROJECT_SOURCE_DIR}/core/io/recording.cc)
foreach(h uff csv block_codec recording)
  set(sources ${fuzz_sources})
  if(h STREQUAL "recording")
    set(sources ${fuzz_sources_recording})
  endif()
  if(MODALAB_FUZZ)
    set(target fuzz_${h})
    add_executable(${target} fuzz_${h}.cc ${sources})
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer ${sanitize})
    target_link_options(${target} PRIVATE -fsanitize=fuzzer ${sanitize})
  else()
    set(target fuzz_${h}_replay)
    add_executable(${target} fuzz_${h}.cc replay_main.cc ${sources})
    target_compile_options(${target} PRIVATE ${sanitize})
    target_link_options(${target} PRIVATE ${sanitize})
    add_test(NAME fuzz_replay_${h} COMMAND ${target} ${corpus_${h}})
    # Leak checking needs ptrace, which containers often refuse; the rest of ASan runs.
    set_tests_properties(fuzz_replay_${h} PROPERTIES LABELS unit TIMEOUT 300
      ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
  endif()
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${target} PRIVATE Eigen3::Eigen nlohmann_json::nlohmann_json ZLIB::ZLIB)
endforeach()

# JSON documents (fuzz_json.cc): the parsers compiled here, instrumented; the numerics
# they validate with (state-space checks, UFF modes of a synthesis case) linked from
# modalab_core as built: the parsing is what is fuzzed. Synthesis specs resolve their
# files against tests/data/fuzz/json-case (the paddle case of core::sim::write_paddle_case).
set(fuzz_json_sources
  ${PROJECT_SOURCE_DIR}/core/control/servo_spec.cc
  ${PROJECT_SOURCE_DIR}/core/synthesis/spec.cc
  ${PROJECT_SOURCE_DIR}/core/reduction/channel_dynamics.cc
  ${PROJECT_SOURCE_DIR}/core/reduction/resonance_indices.cc
  ${PROJECT_SOURCE_DIR}/core/io/json_matrix.cc
  ${PROJECT_SOURCE_DIR}/core/data/dof.cc
  ${PROJECT_SOURCE_DIR}/core/signal/frf_set.cc
  ${PROJECT_SOURCE_DIR}/core/modal/modal_model.cc)
if(MODALAB_FUZZ)
  set(target fuzz_json)
  add_executable(${target} fuzz_json.cc ${fuzz_json_sources})
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer ${sanitize})
  target_link_options(${target} PRIVATE -fsanitize=fuzzer ${sanitize})
else()
  set(target fuzz_json_replay)
  add_executable(${target} fuzz_json.cc replay_main.cc ${fuzz_json_sources})
  target_compile_options(${target} PRIVATE ${sanitize})
  target_link_options(${target} PRIVATE ${sanitize})
  add_test(NAME fuzz_replay_json COMMAND ${target} ${fuzz_data}/fuzz/json)
  set_tests_properties(fuzz_replay_json PROPERTIES LABELS unit TIMEOUT 300
    ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
endif()
target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
# Eigen objects cross between these instrumented files and modalab_core's: Eigen would
# use its own aligned allocator under ASan only (it does not trust an ASan malloc's
# alignment), and a vector allocated on one side and freed on the other would be freed by
# the wrong allocator. glibc's and ASan's malloc both align to 16 bytes, Eigen's need here.
target_compile_definitions(${target} PRIVATE MODALAB_FUZZ_JSON_CASE="${fuzz_data}/fuzz/json-case"
  EIGEN_MALLOC_ALREADY_ALIGNED=1)
target_link_libraries(${target} PRIVATE modalab_core nlohmann_json::nlohmann_json)
