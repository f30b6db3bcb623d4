# test3r_pch_for_torch_sources(SOURCES...)
# The precompiled <torch/torch.h> is a 570 MB file that GCC loads whole, about 11 s per
# translation unit on the 2-core machines: it saves about 12 s on a unit that parses LibTorch's
# frontend headers (model/heads.cc: 22 s against 34 s) and costs 11 s on one that does not
# (tools/cmd_view.cc: 23 s against 12 s). So a source gets it only when its includes, followed
# through the project's own headers, reach a <torch/...> header (test3r_reaches_torch).
function(test3r_reaches_torch file out)
  get_property(known GLOBAL PROPERTY "test3r_torch:${file}" SET)
  if(known)
    get_property(result GLOBAL PROPERTY "test3r_torch:${file}")
    set(${out} ${result} PARENT_SCOPE)
    return()
  endif()
  set_property(GLOBAL PROPERTY "test3r_torch:${file}" FALSE)  # include cycles end here
  set(result FALSE)
  get_filename_component(here ${file} DIRECTORY)
  file(STRINGS ${file} includes REGEX "^#include [<\"]")
  foreach(line ${includes})
    if(line MATCHES "^#include <torch/")
      set(result TRUE)
      break()
    elseif(line MATCHES "^#include \"([^\"]+)\"")
      set(header ${CMAKE_MATCH_1})
      if(EXISTS ${here}/${header})
        set(header ${here}/${header})
      elseif(EXISTS ${PROJECT_SOURCE_DIR}/src/${header})
        set(header ${PROJECT_SOURCE_DIR}/src/${header})
      else()
        continue()  # generated or not ours
      endif()
      test3r_reaches_torch(${header} reaches)
      if(reaches)
        set(result TRUE)
        break()
      endif()
    endif()
  endforeach()
  set_property(GLOBAL PROPERTY "test3r_torch:${file}" ${result})
  set(${out} ${result} PARENT_SCOPE)
endfunction()

# Sets source property PROPERTY to ON on each of SOURCES whose includes do not reach LibTorch.
function(test3r_mark_sources_without_torch property)
  foreach(src ${ARGN})
    test3r_reaches_torch(${src} reaches)
    if(NOT reaches)
      set_source_files_properties(${src} DIRECTORY ${PROJECT_SOURCE_DIR} PROPERTIES ${property} ON)
    endif()
  endforeach()
endfunction()

function(test3r_pch_for_torch_sources)
  test3r_mark_sources_without_torch(SKIP_PRECOMPILE_HEADERS ${ARGN})
endfunction()

# test3r_unity_for_torch_sources(TARGET SOURCES...)
# With TEST3R_UNITY_BUILD, the target's sources that reach LibTorch are compiled a few to a
# unit, so that the 11 s load of the precompiled header is paid once per unit instead of once
# per file (the 46 such units of the `test3r` target were 875 of its 1,015 CPU-seconds); the
# others, a few seconds each without it, stay units of their own.
function(test3r_unity_for_torch_sources target)
  if(NOT TEST3R_UNITY_BUILD)
    return()
  endif()
  set_target_properties(${target} PROPERTIES UNITY_BUILD ON
                        UNITY_BUILD_BATCH_SIZE ${TEST3R_UNITY_BATCH_SIZE})
  test3r_mark_sources_without_torch(SKIP_UNITY_BUILD_INCLUSION ${ARGN})
endfunction()

# test3r_module(NAME DEPS ... [TEST_DEPS ...] [PCH])
# One folder per concern: src/test3r/NAME/*.cc becomes library test3r_NAME, except
#   *_test.cc     the GoogleTest binary test3r_NAME_tests, registered with CTest, linking the
#                 library, TEST_DEPS and the module's test support;
#   *_testing.cc  test support (fixtures, writers of tiny datasets): library test3r_NAME_testing,
#                 for the module's tests and any other test binary, never for the libraries.
function(test3r_module name)
  cmake_parse_arguments(ARG "PCH" "" "DEPS;TEST_DEPS" ${ARGN})
  set(dir ${PROJECT_SOURCE_DIR}/src/test3r/${name})
  file(GLOB all_sources CONFIGURE_DEPENDS ${dir}/*.cc)
  set(lib_sources)
  set(test_sources)
  set(testing_sources)
  foreach(src ${all_sources})
    if(src MATCHES "_test\\.cc$")
      list(APPEND test_sources ${src})
    elseif(src MATCHES "_testing\\.cc$")
      list(APPEND testing_sources ${src})
    else()
      list(APPEND lib_sources ${src})
    endif()
  endforeach()
  if(NOT lib_sources)
    message(FATAL_ERROR "test3r: module ${name} has no sources")
  endif()
  test3r_pch_for_torch_sources(${all_sources})
  add_library(test3r_${name} STATIC ${lib_sources})
  target_include_directories(test3r_${name} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(test3r_${name} PUBLIC ${ARG_DEPS})
  target_compile_options(test3r_${name} PRIVATE ${TEST3R_WARNINGS})
  test3r_unity_for_torch_sources(test3r_${name} ${lib_sources})
  if(ARG_PCH)
    target_precompile_headers(test3r_${name} PRIVATE <torch/torch.h>)
  else()
    target_precompile_headers(test3r_${name} REUSE_FROM test3r_util)
  endif()
  if(NOT TEST3R_BUILD_TESTS)
    return()
  endif()
  set(support)
  if(testing_sources)
    add_library(test3r_${name}_testing STATIC ${testing_sources})
    target_link_libraries(test3r_${name}_testing PUBLIC test3r_${name} ${ARG_TEST_DEPS}
                          GTest::gtest)
    target_compile_options(test3r_${name}_testing PRIVATE ${TEST3R_WARNINGS})
    target_precompile_headers(test3r_${name}_testing REUSE_FROM test3r_util)
    set(support test3r_${name}_testing)
  endif()
  if(test_sources)
    add_executable(test3r_${name}_tests ${test_sources})
    target_link_libraries(test3r_${name}_tests PRIVATE test3r_${name} ${support} ${ARG_TEST_DEPS}
                          GTest::gtest GTest::gtest_main)
    target_compile_options(test3r_${name}_tests PRIVATE ${TEST3R_WARNINGS})
    target_precompile_headers(test3r_${name}_tests REUSE_FROM test3r_util)
    gtest_discover_tests(test3r_${name}_tests DISCOVERY_TIMEOUT 60
                         PROPERTIES ENVIRONMENT "TEST3R_SOURCE_DIR=${PROJECT_SOURCE_DIR};OMP_WAIT_POLICY=PASSIVE")
  endif()
endfunction()
