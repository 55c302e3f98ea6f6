# Compile-fail tests: each source is compiled twice by invoking the compiler from ctest, once as
# an OK twin that must compile and once with -DQUADNAV_EXPECT_ERROR, marked WILL_FAIL.
set(_qn_cf_includes "$<TARGET_PROPERTY:quadnav::quadnav,INTERFACE_INCLUDE_DIRECTORIES>")
set(_qn_cf_eigen "$<TARGET_PROPERTY:Eigen3::Eigen,INTERFACE_INCLUDE_DIRECTORIES>")
set(_qn_cf_flags -std=c++17 -fsyntax-only -fno-exceptions)
if(CMAKE_SYSROOT)
  list(APPEND _qn_cf_flags --sysroot=${CMAKE_SYSROOT})
endif()
foreach(case wrong_jacobian)
  foreach(twin ok error)
    set(_defs "")
    if(twin STREQUAL "error")
      set(_defs -DQUADNAV_EXPECT_ERROR=1)
    endif()
    add_test(NAME compile_fail_${case}_${twin}
      COMMAND ${CMAKE_CXX_COMPILER} ${_qn_cf_flags} ${_defs}
              "-I$<JOIN:${_qn_cf_includes},;-I>" "-I$<JOIN:${_qn_cf_eigen},;-I>"
              ${CMAKE_CURRENT_SOURCE_DIR}/${case}.cpp
      COMMAND_EXPAND_LISTS)
    set_tests_properties(compile_fail_${case}_${twin} PROPERTIES LABELS "compile_fail")
    if(twin STREQUAL "error")
      set_tests_properties(compile_fail_${case}_${twin} PROPERTIES WILL_FAIL TRUE)
    endif()
  endforeach()
endforeach()
