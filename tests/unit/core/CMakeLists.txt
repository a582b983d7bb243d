modalab_unit_test(core_data_test SOURCES data_run_test.cc data_block_codec_test.cc LIBS modalab_core)
modalab_unit_test(core_io_test SOURCES io_uff_test.cc io_time_history_test.cc LIBS modalab_core)
modalab_unit_test(core_control_test SOURCES control_test.cc sim_rig_test.cc LIBS modalab_core)
modalab_unit_test(core_linalg_test SOURCES linalg_test.cc LIBS modalab_core)
