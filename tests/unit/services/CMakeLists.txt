modalab_unit_test(services_common_test SOURCES services_common_test.cc
  LIBS modalab_services_common ${OpenCV_LIBS})
# IngestService in-process: the take -> check -> commit pipeline (IngestPipeline.*).
modalab_unit_test(ingest_service_test SOURCES ingest_service_test.cc
  LIBS modalab_ingest modalab_storage_testing SQLite::SQLite3)
# RequestServer under oversized and flooding requests (issue 15), in one process.
modalab_unit_test(services_rpc_test SOURCES rpc_test.cc LIBS modalab_services_common)
# AnalysisRunSource::store_result: one stored result per request, the reply what is stored.
modalab_unit_test(services_run_reader_test SOURCES run_reader_test.cc LIBS modalab_run_reader)
# Stored results lab-wide: the lookup's reply from a real store, the choice among copies.
modalab_unit_test(services_result_finder_test SOURCES result_finder_test.cc LIBS modalab_run_reader)
