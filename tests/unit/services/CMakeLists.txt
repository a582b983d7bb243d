modalab_unit_test(services_common_test SOURCES services_common_test.cc
  LIBS modalab_services_common ${OpenCV_LIBS})
