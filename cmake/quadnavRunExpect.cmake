# Runs a command and checks its exit code and output: a ctest helper for the CLI tests.
#   cmake "-DCMD=prog|arg1|arg2" -DEXPECT_RC=2 "-DEXPECT_REGEX=error: .*" -P quadnavRunExpect.cmake
# CMD's words are separated by '|' (a ';' list does not survive ctest's quoting); it may start
# with the cross-compiling emulator. stdout and stderr are matched together. With
# -DEXPECT_FILE=F (removed before the run) the command must write F, and F must match
# -DEXPECT_FILE_REGEX when that is given.
if(NOT DEFINED CMD)
  message(FATAL_ERROR "quadnavRunExpect: CMD is not set")
endif()
string(REPLACE "|" ";" CMD "${CMD}")
if(DEFINED EXPECT_FILE)
  file(REMOVE "${EXPECT_FILE}")
endif()
execute_process(COMMAND ${CMD} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
set(all "${out}${err}")
if(DEFINED EXPECT_RC AND NOT rc STREQUAL "${EXPECT_RC}")
  message(FATAL_ERROR "exit code ${rc}, expected ${EXPECT_RC}; output:\n${all}")
endif()
if(DEFINED EXPECT_REGEX AND NOT all MATCHES "${EXPECT_REGEX}")
  message(FATAL_ERROR "output does not match '${EXPECT_REGEX}':\n${all}")
endif()
if(DEFINED EXPECT_FILE)
  if(NOT EXISTS "${EXPECT_FILE}")
    message(FATAL_ERROR "the command did not write ${EXPECT_FILE}; output:\n${all}")
  endif()
  file(READ "${EXPECT_FILE}" written)
  if(DEFINED EXPECT_FILE_REGEX AND NOT written MATCHES "${EXPECT_FILE_REGEX}")
    message(FATAL_ERROR "${EXPECT_FILE} does not match '${EXPECT_FILE_REGEX}'")
  endif()
endif()
message(STATUS "ok (exit ${rc})")
