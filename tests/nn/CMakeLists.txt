iwm_add_test(nn_ops_test nn_ops_test.cpp LIBS iwm_nn TIMEOUT 120)
iwm_add_test(nn_gradcheck_test nn_gradcheck_test.cpp LIBS iwm_nn TIMEOUT 120)
iwm_add_test(nn_golden_test nn_golden_test.cpp LIBS iwm_nn TIMEOUT 60)
iwm_add_test(nn_train_test nn_train_test.cpp LIBS iwm_nn TIMEOUT 120)
# It replaces malloc with glibc's own, which AddressSanitizer's allocator cannot share.
if(NOT IWM_SANITIZE)
  iwm_add_test(nn_alloc_test nn_alloc_test.cpp LIBS iwm_nn TIMEOUT 60)
endif()
iwm_add_test(nn_gemm_test gemm_test.cpp LIBS iwm_nn TIMEOUT 120)
