iwm_add_test(core_rng_test rng_test.cpp LIBS iwm_core)
iwm_add_test(core_thread_pool_test thread_pool_test.cpp LIBS iwm_core)
iwm_add_test(core_atomic_file_test atomic_file_test.cpp LIBS iwm_core)
iwm_add_test(core_dir_commit_test dir_commit_test.cpp LIBS iwm_core)
iwm_add_test(core_safetensors_test safetensors_test.cpp LIBS iwm_core)
iwm_add_test(core_misc_test misc_test.cpp LIBS iwm_core)

# Interop with an independent reader/writer (Python standard library), when python3 exists.
find_program(IWM_PYTHON3 python3)
if(IWM_PYTHON3)
  add_test(NAME core_safetensors_interop
           COMMAND ${IWM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/safetensors_interop.py
                   $<TARGET_FILE:iwm> ${CMAKE_BINARY_DIR}/test_tmp/interop)
  math(EXPR interop_timeout "60 * ${IWM_TEST_TIMEOUT_SCALE}")
  set_tests_properties(core_safetensors_interop PROPERTIES TIMEOUT ${interop_timeout})
endif()
iwm_add_test(core_reader_fuzz_test reader_fuzz_test.cpp LIBS iwm_core TIMEOUT 60)
