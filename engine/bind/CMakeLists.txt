# bind: the only layer that includes Lua headers. A module's binding is compiled when its
# layer exists, and announced to modules.cpp by IWM_HAVE_<LAYER>.
set(bind_sources runtime.cpp modules.cpp bind_core.cpp bind_array.cpp)
set(bind_deps iwm_core PkgConfig::LUA)
set(bind_defs IWM_VERSION="${PROJECT_VERSION}")
foreach(layer dist nn agent assets render sim)
  if(TARGET iwm_${layer})
    # A large binding may be split into bind_<layer>_<part>.cpp files.
    file(GLOB parts RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} CONFIGURE_DEPENDS bind_${layer}_*.cpp)
    list(APPEND bind_sources bind_${layer}.cpp ${parts})
    list(APPEND bind_deps iwm_${layer})
    string(TOUPPER ${layer} up)
    list(APPEND bind_defs IWM_HAVE_${up})
  endif()
endforeach()
iwm_add_library(bind SOURCES ${bind_sources} DEPS ${bind_deps})
target_compile_definitions(iwm_bind PUBLIC ${bind_defs})

# help() in the REPL reads the export lists this binary was built from: embed_api.cmake
# copies the leading comment block of every bind_*.cpp and lua/iwm/*.lua into api_doc.inc
# (rerun when any of them changes), so the help text and docs/lua-api.md share one source.
file(GLOB api_files RELATIVE ${IWM_SOURCE_DIR} CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/bind_*.cpp ${IWM_SOURCE_DIR}/lua/iwm/*.lua)
list(SORT api_files)
set(api_inc ${CMAKE_CURRENT_BINARY_DIR}/api_doc.inc)
list(TRANSFORM api_files PREPEND ${IWM_SOURCE_DIR}/ OUTPUT_VARIABLE api_paths)
list(JOIN api_files "|" api_arg)
add_custom_command(OUTPUT ${api_inc}
  COMMAND ${CMAKE_COMMAND} -DROOT=${IWM_SOURCE_DIR} -DOUT=${api_inc} "-DFILES=${api_arg}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_api.cmake
  DEPENDS ${api_paths} ${CMAKE_CURRENT_SOURCE_DIR}/embed_api.cmake
  COMMENT "Embedding the Lua API export lists for help()" VERBATIM)
target_sources(iwm_bind PRIVATE api_doc.cpp ${api_inc})
target_include_directories(iwm_bind PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
