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
