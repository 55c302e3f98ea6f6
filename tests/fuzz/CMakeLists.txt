# libFuzzer targets, one per file reader (QUADNAV_FUZZ=ON, clang only; see docs/reliability.md
# and scripts/fuzz). Each fuzz_<name>.cpp feeds the bytes through the reader's in-memory entry
# point and checks the reader's promises; corpus/<name>/ holds its seeds (cut from the real files
# of tests/data), regressions/<name>/ the inputs that once broke it, dict/ the keywords of each
# format (targets.txt says which dictionary a target uses).
set(QUADNAV_FUZZ_SANITIZERS "fuzzer,address,undefined")
# targets.txt: one line per target (name, dictionary, reader); scripts/fuzz reads it too.
file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/targets.txt _lines REGEX "^[a-zA-Z]")
set(QUADNAV_FUZZ_TARGETS "")
foreach(line IN LISTS _lines)
  string(REGEX MATCH "^[A-Za-z0-9_]+" _name "${line}")
  list(APPEND QUADNAV_FUZZ_TARGETS ${_name})
endforeach()
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/targets.txt)

foreach(name IN LISTS QUADNAV_FUZZ_TARGETS)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE quadnav::quadnav quadnav_project_options)
  target_include_directories(fuzz_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}
                             ${PROJECT_SOURCE_DIR}/examples/desktop)
  target_compile_definitions(fuzz_${name} PRIVATE QUADNAV_ENABLE_ASSERTS=1)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=${QUADNAV_FUZZ_SANITIZERS}
                         -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g -O1)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=${QUADNAV_FUZZ_SANITIZERS})
  set_target_properties(fuzz_${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  # The seeds and the kept regressions, each run once (no fuzzing): a quick check for ctest.
  set(_inputs "")
  foreach(dir corpus regressions)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/${name})
      list(APPEND _inputs ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/${name})
    endif()
  endforeach()
  if(_inputs)
    add_test(NAME fuzz_${name}_inputs COMMAND fuzz_${name} -runs=0 ${_inputs})
    set_tests_properties(fuzz_${name}_inputs PROPERTIES LABELS "fuzz")
  endif()
endforeach()
# The replay tool's header includes imgcodecs (its image loader, unused by the target).
quadnav_find_opencv(imgcodecs)
target_link_libraries(fuzz_replay_ground_truth PRIVATE opencv_imgcodecs)
list(TRANSFORM QUADNAV_FUZZ_TARGETS PREPEND fuzz_ OUTPUT_VARIABLE _fuzz_executables)
add_custom_target(quadnav_fuzzers)
add_dependencies(quadnav_fuzzers ${_fuzz_executables})
