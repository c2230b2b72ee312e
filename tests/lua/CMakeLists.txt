# Every tests/lua/*_test.lua is a ctest run by iwm. A test may set its timeout with a
# first-line comment "-- timeout: N".
file(GLOB lua_tests ${CMAKE_CURRENT_SOURCE_DIR}/*_test.lua)
foreach(t ${lua_tests})
  file(STRINGS ${t} first LIMIT_COUNT 1)
  set(timeout 300)
  if(first MATCHES "^-- timeout: ([0-9]+)")
    set(timeout ${CMAKE_MATCH_1})
  endif()
  iwm_add_lua_test(${t} TIMEOUT ${timeout})
endforeach()

# docs/lua-api.md must match the binding export lists and the live iwm table.
add_test(NAME lua_api_doc COMMAND iwm ${IWM_SOURCE_DIR}/scripts/lua_api.lua --check)
math(EXPR api_timeout "60 * ${IWM_TEST_TIMEOUT_SCALE}")
set_tests_properties(lua_api_doc PROPERTIES TIMEOUT ${api_timeout} LABELS lua)
