iwm_add_test(app_repl_test repl_test.cpp LIBS util TIMEOUT 60)
target_compile_definitions(app_repl_test PRIVATE IWM_EXE="$<TARGET_FILE:iwm>")
add_dependencies(app_repl_test iwm)
