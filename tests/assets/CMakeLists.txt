iwm_add_test(assets_mesh_test mesh_test.cpp LIBS iwm_assets TIMEOUT 120)
iwm_add_test(assets_sdf_test sdf_test.cpp LIBS iwm_assets TIMEOUT 300)
iwm_add_test(assets_generator_test generator_test.cpp LIBS iwm_assets TIMEOUT 200)
iwm_add_test(assets_automate_test automate_test.cpp LIBS iwm_assets TIMEOUT 300)
