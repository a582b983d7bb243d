# cyclone_interop (docs/dds.md, "Interoperability"): cyclone_reader, a Cyclone DDS reader
# built with Cyclone's idlc from the same idl/modalab.idl that fastddsgen compiles for
# modalab, reads the run and channel descriptions that modalab-acquire publishes while
# modalab-ingestd records the run. Needs cyclonedds-dev (CMake package CycloneDDS) and
# idlc (cyclonedds-tools); without them the test is left out with a warning.
find_package(CycloneDDS 0.10 CONFIG QUIET)
if(NOT CycloneDDS_FOUND)
  message(WARNING "CycloneDDS not found (cyclonedds-dev, cyclonedds-tools): "
                  "the cyclone_interop test is not built")
  return()
endif()

# Final extensibility said explicitly: it is how fastddsgen 2.3 treats the structs (XCDR1).
idlc_generate(TARGET modalab_cyclone_idl
  FILES ${PROJECT_SOURCE_DIR}/idl/modalab.idl
  DEFAULT_EXTENSIBILITY final)

add_executable(cyclone_reader cyclone_reader.c)
target_link_libraries(cyclone_reader PRIVATE modalab_cyclone_idl CycloneDDS::ddsc)
set_target_properties(cyclone_reader PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON)
# idlc's generated C is compiled into this target but is not ours to warn about.
set_source_files_properties(${CMAKE_CURRENT_BINARY_DIR}/modalab.c PROPERTIES COMPILE_OPTIONS -w)

find_program(MODALAB_BASH bash REQUIRED)
add_test(NAME cyclone_interop
  COMMAND ${MODALAB_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/../cyclone_interop.sh
    $<TARGET_FILE:modalab-ingestd> $<TARGET_FILE:modalab-acquire>
    $<TARGET_FILE:cyclone_reader> ${PROJECT_SOURCE_DIR}/deploy/qos/modalab.xml)
# The script picks a free domain id in 41..49 and its own partition and directory; the lock
# keeps a `ctest -j` from running it twice at once in one build tree.
set_tests_properties(cyclone_interop PROPERTIES LABELS integration TIMEOUT 60
  RESOURCE_LOCK modalab_cyclone_interop)
# The same secured (issue 14): Cyclone DDS's own security plugins with a viewer identity
# of a keystore modalab made read the run and its stored ack; without an identity, nothing.
add_test(NAME cyclone_interop_secured
  COMMAND ${MODALAB_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/../cyclone_interop.sh
    --secure $<TARGET_FILE:modalab>
    $<TARGET_FILE:modalab-ingestd> $<TARGET_FILE:modalab-acquire>
    $<TARGET_FILE:cyclone_reader> ${PROJECT_SOURCE_DIR}/deploy/qos/modalab.xml)
set_tests_properties(cyclone_interop_secured PROPERTIES LABELS integration TIMEOUT 60
  RESOURCE_LOCK modalab_cyclone_interop)
