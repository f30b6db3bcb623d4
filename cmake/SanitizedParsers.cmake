# ASan + UBSan build of the file-format parsers and their tests. These parsers read untrusted files
# (safetensors headers, pickles, JSON configs, PLY, image headers) and do not need LibTorch, so the
# build is small.
set(SAN_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
set(SRC ${PROJECT_SOURCE_DIR}/src/test3r)
add_library(test3r_parsers_san STATIC
  ${SRC}/util/fs.cc ${SRC}/util/testing.cc
  ${SRC}/io/safetensors_format.cc ${SRC}/io/pickle.cc ${SRC}/io/python_literal.cc ${SRC}/io/json.cc
  ${SRC}/io/ply.cc ${SRC}/model/config.cc ${SRC}/recon/cameras_json.cc
  ${SRC}/image/image_header.cc)
target_include_directories(test3r_parsers_san PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(test3r_parsers_san PUBLIC nlohmann_json::nlohmann_json)
target_compile_options(test3r_parsers_san PUBLIC ${SAN_FLAGS} PRIVATE ${TEST3R_WARNINGS})
target_link_options(test3r_parsers_san PUBLIC ${SAN_FLAGS})
add_executable(test3r_parsers_san_tests
  ${SRC}/io/safetensors_format_test.cc ${SRC}/io/pickle_test.cc ${SRC}/io/python_literal_test.cc
  ${SRC}/io/json_test.cc ${SRC}/io/ply_test.cc ${SRC}/model/config_test.cc
  ${SRC}/recon/cameras_json_test.cc ${SRC}/image/image_header_test.cc)
target_link_libraries(test3r_parsers_san_tests PRIVATE test3r_parsers_san GTest::gtest GTest::gtest_main)
target_compile_options(test3r_parsers_san_tests PRIVATE ${TEST3R_WARNINGS})
gtest_discover_tests(test3r_parsers_san_tests TEST_PREFIX "san." DISCOVERY_TIMEOUT 60
                     PROPERTIES ENVIRONMENT "TEST3R_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
