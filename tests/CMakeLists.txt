include(GoogleTest)

# modalab_unit_test(NAME SOURCES... LIBS ...): one gtest binary, tests discovered by CTest.
# Tests find shared sample files through MODALAB_SHARED_DATA (../shared/data) and their
# own golden files through MODALAB_TEST_DATA (tests/data).
get_filename_component(MODALAB_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
function(modalab_unit_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    MODALAB_SHARED_DATA="${MODALAB_SHARED_DATA}"
    MODALAB_TEST_DATA="${PROJECT_SOURCE_DIR}/tests/data")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 LABELS unit)
endfunction()

add_subdirectory(unit/core)
add_subdirectory(unit/storage)
if(MODALAB_WITH_SERVICES)
  add_subdirectory(unit/services)
  add_subdirectory(integration)
endif()
