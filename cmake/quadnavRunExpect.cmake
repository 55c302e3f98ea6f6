# Runs a command and checks its exit code and output: a ctest helper for the CLI tests.
#   cmake "-DCMD=prog|arg1|arg2" -DEXPECT_RC=2 "-DEXPECT_REGEX=error: .*" -P quadnavRunExpect.cmake
# CMD's words are separated by '|' (a ';' list does not survive ctest's quoting); it may start
# with the cross-compiling emulator. stdout and stderr are matched together.
if(NOT DEFINED CMD)
  message(FATAL_ERROR "quadnavRunExpect: CMD is not set")
endif()
string(REPLACE "|" ";" CMD "${CMD}")
execute_process(COMMAND ${CMD} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
set(all "${out}${err}")
if(DEFINED EXPECT_RC AND NOT rc STREQUAL "${EXPECT_RC}")
  message(FATAL_ERROR "exit code ${rc}, expected ${EXPECT_RC}; output:\n${all}")
endif()
if(DEFINED EXPECT_REGEX AND NOT all MATCHES "${EXPECT_REGEX}")
  message(FATAL_ERROR "output does not match '${EXPECT_REGEX}':\n${all}")
endif()
message(STATUS "ok (exit ${rc})")
