# The style gate: C++ sources follow .clang-format (tests/style/format_check.sh; skipped
# when clang-format is missing). IWM_FORMAT_BASE=<rev> in the environment limits it to the
# files changed since that revision.
add_test(NAME style.clang_format COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/format_check.sh ${IWM_SOURCE_DIR})
set_tests_properties(style.clang_format PROPERTIES TIMEOUT 180 SKIP_RETURN_CODE 77 LABELS style)
