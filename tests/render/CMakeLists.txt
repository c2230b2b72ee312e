# render tests (budget: under a minute together on the 2-core CI machine).
if(NOT TARGET iwm_render)
  return()
endif()
iwm_add_test(render_camera_test camera_test.cpp LIBS iwm_render TIMEOUT 120)
iwm_add_test(render_noise_test noise_test.cpp LIBS iwm_render TIMEOUT 60)
iwm_add_test(render_decimate_test decimate_test.cpp LIBS iwm_render TIMEOUT 60)
iwm_add_test(render_image_io_test image_io_test.cpp LIBS iwm_render ${OpenCV_LIBS} TIMEOUT 60)
iwm_add_test(render_camera_spec_test camera_spec_test.cpp LIBS iwm_render TIMEOUT 60)
