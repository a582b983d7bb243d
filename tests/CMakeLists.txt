include(GoogleTest)

# modalab_unit_test(NAME SOURCES... LIBS ...): one gtest binary, tests discovered by CTest.
# Tests find shared sample files through MODALAB_SHARED_DATA (../shared/data) and their
# own golden files through MODALAB_TEST_DATA (tests/data).
# The workplace keeps them beside the checkout (../shared); a clone elsewhere on the same
# machine finds them at /work/shared. Tests that need them fail (never skip) without them.
set(MODALAB_SHARED_DATA "" CACHE PATH "the shared sample data folder (../shared/data)")
if(NOT MODALAB_SHARED_DATA)
  foreach(candidate "${PROJECT_SOURCE_DIR}/../shared/data" "/work/shared/data")
    get_filename_component(candidate "${candidate}" ABSOLUTE)
    if(EXISTS "${candidate}/uff")
      set(MODALAB_SHARED_DATA "${candidate}")
      break()
    endif()
  endforeach()
endif()
if(NOT MODALAB_SHARED_DATA)
  message(WARNING "shared sample data (../shared/data) not found: the tests that read it will fail; set MODALAB_SHARED_DATA")
  set(MODALAB_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data")
endif()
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
add_subdirectory(fuzz)
if(MODALAB_WITH_SERVICES)
  add_subdirectory(unit/services)
  add_subdirectory(integration)
endif()

# core's layers (docs/architecture.md): each folder includes only the folders below it.
find_program(MODALAB_LAYERING_BASH bash REQUIRED)
add_test(NAME core_layering COMMAND ${MODALAB_LAYERING_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/layering_test.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(core_layering PROPERTIES LABELS unit TIMEOUT 60)
# Every C++ source as clang-format writes it (.clang-format; deploy/install-deps.sh installs it).
add_test(NAME source_format COMMAND ${MODALAB_LAYERING_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/format_test.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(source_format PROPERTIES LABELS unit TIMEOUT 300)
