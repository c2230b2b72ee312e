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
