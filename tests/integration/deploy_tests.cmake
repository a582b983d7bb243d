# Deployment tests (docs/deploy.md): the compose topology as plain processes.
# Included from tests/integration/CMakeLists.txt: include(deploy_tests.cmake)
#
# discovery_server: a Fast DDS Discovery Server on 127.0.0.1, ingestd, acquire and the CLI
#   as its UDP-only clients (deploy/qos/modalab-discovery-client.xml). Domain 51.
# netns: the same across two network namespaces joined by a veth pair ("two hosts").
#   Domain 52. Needs root (CAP_SYS_ADMIN + CAP_NET_ADMIN); skipped (exit 77) without.
# Both need fast-discovery-server (fastdds-tools) and iproute2 (ss, ip).

find_program(MODALAB_BASH bash REQUIRED)

# netns_partition: the link between the two namespaces cut for 30 s under a real-time
#   stream, then healed: the run completes by itself, whole and bit-exact. Domain 53.
# netns_handshake: a secured CLI whose first participant never finishes its security
#   handshake (its discovery port dropped by tc in a namespace of its own) joins again as
#   a new participant; when the same partner stalls again it goes on without joining a
#   third time. Domain 55.
foreach(_deploy_test discovery_server netns netns_partition netns_handshake)
  add_test(NAME deploy.${_deploy_test}
    COMMAND ${MODALAB_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/${_deploy_test}_test.sh
      $<TARGET_FILE:modalab-ingestd> $<TARGET_FILE:modalab-acquire> $<TARGET_FILE:modalab>
      ${PROJECT_SOURCE_DIR}/deploy/qos)
  set_tests_properties(deploy.${_deploy_test} PROPERTIES
    LABELS "integration;deploy" TIMEOUT 180 SKIP_RETURN_CODE 77
    FIXTURES_REQUIRED dds_shm)
endforeach()

# netns_lab: three hosts on a bridge, two Discovery Servers, one ingest shard and three
#   modald (issue 17): a run fitted across hosts, 30 requests stored once each, a serving
#   instance killed and taken over, one Discovery Server killed. Domain 54.
add_test(NAME deploy.netns_lab
  COMMAND ${MODALAB_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/netns_lab_test.sh
    $<TARGET_FILE:modalab-ingestd> $<TARGET_FILE:modalab-acquire> $<TARGET_FILE:modalab>
    ${PROJECT_SOURCE_DIR}/deploy/qos)
set_tests_properties(deploy.netns_lab PROPERTIES
  LABELS "integration;deploy" TIMEOUT 300 SKIP_RETURN_CODE 77 FIXTURES_REQUIRED dds_shm)
