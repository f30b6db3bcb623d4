# libFuzzer targets for the torch-free file-format parsers (fuzz/*_fuzz.cc), under ASan + UBSan.
# Needs clang (CMAKE_CXX_COMPILER=clang++); scripts/fuzz.sh configures, builds and runs them.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "TEST3R_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++), not "
                      "${CMAKE_CXX_COMPILER_ID}")
endif()
set(FUZZ_SAN -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
set(SRC ${PROJECT_SOURCE_DIR}/src/test3r)
# The parsers get coverage instrumentation only (fuzzer-no-link); libFuzzer's main is linked into
# each target.
add_library(test3r_parsers_fuzz STATIC
  ${SRC}/util/fs.cc
  ${SRC}/io/safetensors_format.cc ${SRC}/io/pickle.cc ${SRC}/io/python_literal.cc ${SRC}/io/json.cc
  ${SRC}/io/ply.cc ${SRC}/model/config.cc ${SRC}/recon/cameras_json.cc
  ${SRC}/image/image_header.cc)
target_include_directories(test3r_parsers_fuzz PUBLIC ${PROJECT_SOURCE_DIR}/src ${PROJECT_SOURCE_DIR})
target_link_libraries(test3r_parsers_fuzz PUBLIC nlohmann_json::nlohmann_json)
target_compile_options(test3r_parsers_fuzz PUBLIC ${FUZZ_SAN} -fsanitize=fuzzer-no-link
                       PRIVATE ${TEST3R_WARNINGS})
target_link_options(test3r_parsers_fuzz PUBLIC ${FUZZ_SAN})

file(GLOB TEST3R_FUZZ_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/fuzz/*_fuzz.cc)
foreach(source ${TEST3R_FUZZ_SOURCES})
  get_filename_component(name ${source} NAME_WE)  # e.g. ply_fuzz
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE test3r_parsers_fuzz)
  target_compile_options(${name} PRIVATE ${TEST3R_WARNINGS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endforeach()
