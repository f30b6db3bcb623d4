cmake_minimum_required(VERSION 3.18)
project(test3r VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# The core (network, prompts, TTT, alignment optimiser, tensor file parsers) needs only LibTorch and
# header-only libraries, so it builds on GPU machines that have nothing but a PyTorch install.
option(TEST3R_CORE_ONLY "Build only the LibTorch core, its tests and the benchmark" OFF)
option(TEST3R_BUILD_TESTS "Build the GoogleTest suites" ON)
option(TEST3R_UNITY_BUILD "Compile the libraries' LibTorch sources a few to a unit (faster full builds)" ON)
set(TEST3R_UNITY_BATCH_SIZE 4 CACHE STRING "Sources per unity unit with TEST3R_UNITY_BUILD")
option(TEST3R_SANITIZE_PARSERS "Build only the parser tests with ASan+UBSan (no LibTorch)" OFF)
option(TEST3R_FUZZ "Build only the libFuzzer targets of the parsers (clang, no LibTorch)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

set(TEST3R_WARNINGS -Wall -Wextra -Werror)
include(cmake/Test3rModule.cmake)

find_package(nlohmann_json REQUIRED)
if(TEST3R_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  include(GoogleTest)
endif()

if(TEST3R_SANITIZE_PARSERS)
  include(cmake/SanitizedParsers.cmake)
  return()
endif()
if(TEST3R_FUZZ)
  include(cmake/Fuzz.cmake)
  return()
endif()

find_package(Torch REQUIRED)
set(CMAKE_CXX_FLAGS "${CMAKE_CXX_FLAGS} ${TORCH_CXX_FLAGS}")
# LibTorch 2.x's config adds cxx_std_20 to its targets' requirements; 1.13 builds as C++17.
message(STATUS "test3r: LibTorch ${Torch_VERSION} (${TORCH_LIBRARY})")
if(Torch_VERSION VERSION_GREATER_EQUAL 2 AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU"
   AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  # GCC 12 in C++20 mode reports impossible memcpy bounds inside std::string's constexpr operator+
  # ("text" + std::string; GCC bug 105651), as the three warnings below. The C++17 build of LibTorch
  # 1.13 keeps them on, so real overflows are still reported there.
  list(APPEND TEST3R_WARNINGS -Wno-stringop-overflow -Wno-array-bounds -Wno-restrict)
endif()
# scripts/setup.sh --libtorch pip: a second LibTorch on a machine that also has Debian's must not
# be mixed with it (find_library prefers system folders).
set(TEST3R_EXPECT_TORCH_DIR "" CACHE PATH "LibTorch's libraries must come from this folder")
if(TEST3R_EXPECT_TORCH_DIR)
  foreach(lib IN ITEMS TORCH_LIBRARY c10_LIBRARY)
    string(FIND "${${lib}}" "${TEST3R_EXPECT_TORCH_DIR}/" at)
    if(NOT at EQUAL 0)
      message(FATAL_ERROR "${lib} is ${${lib}}, not under ${TEST3R_EXPECT_TORCH_DIR}")
    endif()
  endforeach()
endif()
if(NOT TEST3R_CORE_ONLY)
  include(cmake/Python.cmake)  # TEST3R_PYTHON; before the libraries (position-independent code)
endif()

# ---- core: LibTorch + header-only ----
# Each module's DEPS are the modules its library code includes (docs/design.md lists the same,
# and the module_dependencies test checks the includes against that list).
test3r_module(util   DEPS torch nlohmann_json::nlohmann_json PCH)
# at::parallel_for is a header template that runs its whole range on the calling thread unless
# the caller is compiled with OpenMP (_OPENMP; LibTorch's CPU threading is OpenMP's in Debian's
# build and the PyPI wheel's): the fused attention and the alignment's pairwise term call it,
# so everything that links the core compiles with -fopenmp (the precompiled header included).
find_package(OpenMP REQUIRED)
target_link_libraries(test3r_util PUBLIC OpenMP::OpenMP_CXX)
test3r_module(io     DEPS test3r_util)
test3r_module(model  DEPS test3r_io)
test3r_module(align  DEPS test3r_util TEST_DEPS test3r_io)
test3r_module(ttt    DEPS test3r_model)

if(NOT TEST3R_CORE_ONLY)
  find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
  find_package(CLI11 REQUIRED)
  find_package(Open3D REQUIRED)
  find_package(TinyGLTF REQUIRED)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(LIBEXIF REQUIRED IMPORTED_TARGET libexif)  # EXIF focal priors (image/exif.h)
  test3r_module(image    DEPS test3r_util ${OpenCV_LIBS} PkgConfig::LIBEXIF TEST_DEPS test3r_io)
  test3r_module(pose     DEPS test3r_align ${OpenCV_LIBS} TEST_DEPS test3r_io)
  if(TARGET test3r_ttt_tests)  # the TTT behaviour test reads the sample photos
    target_link_libraries(test3r_ttt_tests PRIVATE test3r_image)
    target_compile_definitions(test3r_ttt_tests PRIVATE TEST3R_HAVE_IMAGE_IO=1)
  endif()
  test3r_module(recon    DEPS test3r_model test3r_ttt test3r_pose test3r_image)
  include(cmake/Viewer.cmake)  # test3r_viewer: the browser page, with three.js embedded
  test3r_module(exporter DEPS test3r_align test3r_image test3r_io test3r_viewer TinyGLTF::TinyGLTF
                         Open3D::Open3D)
  test3r_module(synth    DEPS test3r_util ${OpenCV_LIBS})
  test3r_module(eval     DEPS test3r_recon Open3D::Open3D TEST_DEPS test3r_synth)
  test3r_module(train    DEPS test3r_eval TEST_DEPS test3r_synth)
  test3r_module(demo     DEPS test3r_eval test3r_exporter test3r_synth)
  test3r_module(perf     DEPS test3r_recon test3r_synth)
endif()

# ---- the CLI: tools/ parses flags and calls the libraries ----
if(NOT TEST3R_CORE_ONLY)
  file(GLOB TEST3R_TOOL_SOURCES CONFIGURE_DEPENDS tools/*.cc)
  list(FILTER TEST3R_TOOL_SOURCES EXCLUDE REGEX "_test(ing)?\\.cc$")
  add_executable(test3r_cli ${TEST3R_TOOL_SOURCES})
  test3r_pch_for_torch_sources(${TEST3R_TOOL_SOURCES})
  # The commands are thin, and each parses CLI11 and the library headers again (20-30 s a unit
  # on 2 cores): compiled as a few unity units, the CLI takes a third of the time.
  set_target_properties(test3r_cli PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
  set_target_properties(test3r_cli PROPERTIES OUTPUT_NAME test3r)
  target_link_libraries(test3r_cli PRIVATE test3r_demo test3r_perf test3r_train test3r_exporter
                        CLI11::CLI11)
  target_compile_options(test3r_cli PRIVATE ${TEST3R_WARNINGS})
  target_compile_definitions(test3r_cli PRIVATE
    TEST3R_DEFAULT_MODEL_DIR="${PROJECT_SOURCE_DIR}/models/test3r_small"
    TEST3R_VERSION="${PROJECT_VERSION}")
  target_precompile_headers(test3r_cli REUSE_FROM test3r_util)
  if(TEST3R_BUILD_TESTS)
    # End-to-end suites that drive the real binary (tools/*_test.cc, helpers in cli_testing.cc);
    # they write their inputs with the libraries they link.
    file(GLOB TEST3R_CLI_TEST_SOURCES CONFIGURE_DEPENDS tools/*_test.cc tools/*_testing.cc)
    add_executable(test3r_cli_tests ${TEST3R_CLI_TEST_SOURCES})
    test3r_pch_for_torch_sources(${TEST3R_CLI_TEST_SOURCES})
    target_link_libraries(test3r_cli_tests PRIVATE test3r_model test3r_image test3r_image_testing
                          GTest::gtest GTest::gtest_main)
    target_compile_definitions(test3r_cli_tests PRIVATE TEST3R_CLI_PATH="$<TARGET_FILE:test3r_cli>")
    target_compile_options(test3r_cli_tests PRIVATE ${TEST3R_WARNINGS})
    target_precompile_headers(test3r_cli_tests REUSE_FROM test3r_util)
    add_dependencies(test3r_cli_tests test3r_cli)
    gtest_discover_tests(test3r_cli_tests DISCOVERY_TIMEOUT 60
                         PROPERTIES ENVIRONMENT "TEST3R_SOURCE_DIR=${PROJECT_SOURCE_DIR};OMP_WAIT_POLICY=PASSIVE")
  endif()
endif()

# ---- the Python module: python/ calls the same library APIs as the CLI ----
if(TEST3R_PYTHON AND NOT TEST3R_CORE_ONLY)  # the option stays cached when a tree turns core-only
  test3r_python_module()
endif()

# docs/design.md's dependency table against the includes of every module's library code.
if(TEST3R_BUILD_TESTS)
  add_test(NAME module_dependencies
           COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
                   -P ${PROJECT_SOURCE_DIR}/cmake/CheckModuleDependencies.cmake)
endif()

# ---- benchmarks ----
find_package(benchmark QUIET)
if(benchmark_FOUND)
  file(GLOB TEST3R_BENCH_SOURCES CONFIGURE_DEPENDS bench/*.cc)
  add_executable(test3r_bench ${TEST3R_BENCH_SOURCES})
  test3r_pch_for_torch_sources(${TEST3R_BENCH_SOURCES})
  target_link_libraries(test3r_bench PRIVATE test3r_model benchmark::benchmark)
  target_compile_options(test3r_bench PRIVATE ${TEST3R_WARNINGS})
  target_precompile_headers(test3r_bench REUSE_FROM test3r_util)
endif()
