iwm_add_library(app SOURCES host.cpp repl.cpp DEPS iwm_bind PRIVATE_DEPS PkgConfig::LIBEDIT)
target_compile_definitions(iwm_app PRIVATE IWM_SOURCE_ROOT="${IWM_SOURCE_DIR}"
  IWM_INSTALL_DATADIR="share/iwm")
add_executable(iwm main.cpp)
target_link_libraries(iwm PRIVATE iwm_app)
set_target_properties(iwm PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
install(TARGETS iwm RUNTIME DESTINATION bin)
install(DIRECTORY ${IWM_SOURCE_DIR}/lua ${IWM_SOURCE_DIR}/scenes ${IWM_SOURCE_DIR}/models
        ${IWM_SOURCE_DIR}/scripts DESTINATION share/iwm)
