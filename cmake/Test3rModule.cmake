# test3r_pch_for_torch_sources(SOURCES...)
# The precompiled <torch/torch.h> is a 570 MB file that GCC loads whole: about 11 s per translation
# unit on the 2-core machines, more than a light source takes to compile (a CLI command parses in
# 8-12 s without it, 20-25 s with it). Only the sources that include <torch/torch.h> themselves
# (where it saves about 12 s) get it.
function(test3r_pch_for_torch_sources)
  foreach(src ${ARGN})
    file(STRINGS ${src} includes_torch REGEX "^#include <torch/torch\\.h>")
    if(NOT includes_torch)
      set_source_files_properties(${src} DIRECTORY ${PROJECT_SOURCE_DIR}
                                  PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
    endif()
  endforeach()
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
